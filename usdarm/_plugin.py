"""Finding and registering the codeless schema plugin.

USD reads plugInfo.json files only when asked; a type registered after a stage
has been opened stays unknown to that stage, so ``import usdarm`` registers
first, before any other usdarm module touches a stage. Importing USD's
libraries costs about half a second, which ``import usdarm`` and ``usdarm
--help`` need not pay: when no pxr module is loaded yet, the plugin folder is
added to PXR_PLUGINPATH_NAME, which USD reads as its libraries load, so the
schema is registered by whatever first imports pxr; when pxr is loaded
already, the folder is registered through Plug at once. Every usdarm module
that reads or writes stages calls ``register()`` as it is imported, which
checks that the schema is known.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

from . import tokens

PLUGIN_NAME = "usdArm"
#: The environment variable USD reads its plugin folders from (os.pathsep-separated).
PLUGIN_PATH_VARIABLE = "PXR_PLUGINPATH_NAME"


def schema_path() -> Path:
    """Folder holding plugInfo.json and generatedSchema.usda (for PXR_PLUGINPATH_NAME)."""
    # Installed wheels map schemas/ to the package usdarm.schemas; a source
    # checkout (and an editable install) has it beside the package.
    spec = importlib.util.find_spec("usdarm.schemas")
    if spec is not None and spec.submodule_search_locations:
        for location in spec.submodule_search_locations:
            if (Path(location) / "plugInfo.json").is_file():
                return Path(location).resolve()
    return (Path(__file__).resolve().parent.parent / "schemas").resolve()


def _pxr_loaded() -> bool:
    """Whether any pxr module is imported (usd-core's libraries then have read the plugin path)."""
    return any(name == "pxr" or name.startswith("pxr.") for name in sys.modules)


def register_lazily() -> None:
    """Register the schema without importing pxr where none is loaded yet (the module doc)."""
    if _pxr_loaded():
        register()
        return
    folder = str(schema_path())
    current = os.environ.get(PLUGIN_PATH_VARIABLE, "")
    if folder not in current.split(os.pathsep):
        os.environ[PLUGIN_PATH_VARIABLE] = os.pathsep.join(p for p in (folder, current) if p)


def register() -> None:
    """Register the usdArm schema plugin once (a no-op when already known) and check that it is."""
    from pxr import Plug, Usd

    # Ask Plug, not Usd.SchemaRegistry: the schema registry is built once, on
    # first use, so touching it before registering would freeze it without us.
    if Plug.Registry().GetPluginWithName(PLUGIN_NAME) is None:
        Plug.Registry().RegisterPlugins([str(schema_path())])
    if Usd.SchemaRegistry().FindConcretePrimDefinition(tokens.POINT_MUSCLE) is None:
        raise ImportError(f"usdarm: the usdArm schema did not register from {schema_path()}")
