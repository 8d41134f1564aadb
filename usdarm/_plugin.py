"""Finding and registering the codeless schema plugin.

USD reads plugInfo.json files only when asked; a type registered after a stage
has been opened stays unknown to that stage, so ``import usdarm`` registers
first, before any other usdarm module touches a stage.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from pxr import Plug, Usd

from . import tokens

PLUGIN_NAME = "usdArm"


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


def register() -> None:
    """Register the usdArm schema plugin once; a no-op when already known."""
    # Ask Plug, not Usd.SchemaRegistry: the schema registry is built once, on
    # first use, so touching it before registering would freeze it without us.
    if Plug.Registry().GetPluginWithName(PLUGIN_NAME) is None:
        Plug.Registry().RegisterPlugins([str(schema_path())])
    if Usd.SchemaRegistry().FindConcretePrimDefinition(tokens.POINT_MUSCLE) is None:
        raise ImportError(f"usdarm: the usdArm schema did not register from {schema_path()}")
