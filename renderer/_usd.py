"""The one place the renderer imports `pxr` from.

Tessera's codeless schema (schemas/tessera) must be known to usd-core before the schema
registry is first built, which happens lazily on first use of a schema. Every renderer
module imports pxr through here, so the plugin path is set before pxr is imported; if
pxr was already imported by someone else, the plugin is registered explicitly (this
still works while no stage has been opened).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

SCHEMA_PLUGIN_DIR = Path(__file__).resolve().parents[1] / "schemas" / "tessera"

# Any pxr module (even Ar or Tf alone) may have read PXR_PLUGINPATH_NAME already.
_pxr_was_loaded = any(name.startswith("pxr.") for name in sys.modules)
_paths = [p for p in os.environ.get("PXR_PLUGINPATH_NAME", "").split(os.pathsep) if p]
if str(SCHEMA_PLUGIN_DIR) not in _paths:
    os.environ["PXR_PLUGINPATH_NAME"] = os.pathsep.join([str(SCHEMA_PLUGIN_DIR), *_paths])

from pxr import (  # noqa: E402 (after the plugin path)
    Ar,
    Gf,
    Plug,
    Sdf,
    Sdr,
    Tf,
    Usd,
    UsdGeom,
    UsdLux,
    UsdRender,
    UsdShade,
    UsdSkel,
    UsdVol,
    Vt,
)

if _pxr_was_loaded:  # the environment variable came too late for this process
    Plug.Registry().RegisterPlugins(str(SCHEMA_PLUGIN_DIR))

__all__ = [
    "SCHEMA_PLUGIN_DIR",
    "Ar",
    "Gf",
    "Plug",
    "Sdf",
    "Sdr",
    "Tf",
    "Usd",
    "UsdGeom",
    "UsdLux",
    "UsdRender",
    "UsdShade",
    "UsdSkel",
    "UsdVol",
    "Vt",
    "schema_loaded",
]


def schema_loaded() -> bool:
    """True when usd-core knows TesseraRenderSettingsAPI (the plugin was found)."""
    return bool(Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("TesseraRenderSettingsAPI"))
