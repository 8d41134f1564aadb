"""usdarm: an anatomically based arm rig for USD pipelines (Min et al. 2000).

Importing the package registers the usdArm schema plugin before anything else
can open a stage, without importing USD itself (see usdarm._plugin).
"""

from ._plugin import register_lazily as _register_schema, schema_path

_register_schema()

__version__ = "0.1.0"
__all__ = ["schema_path", "__version__"]
