"""Volume stages built by code for tests/volumes and bench/volume_cloud.py.

`volume()` defines a Volume with one OpenVDBAsset per field; `volume_material()` a
Material whose outputs:volume is a TesseraVolume shader with the given inputs (USD
names). VDB files are written by the tests through `_core.write_vdb`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from recording_sink import RecordingSink

from tessera.renderer._usd import Gf, Sdf, Usd, UsdShade, UsdVol
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.scene import StageDelegate
from tessera.renderer.delegate.sync import DelegateOptions

# TesseraVolume input types (schemas/tessera/shaders/shaderDefs.usda)
INPUT_TYPES = {
    "densityScale": Sdf.ValueTypeNames.Float,
    "scatteringColor": Sdf.ValueTypeNames.Color3f,
    "absorptionColor": Sdf.ValueTypeNames.Color3f,
    "emissionColor": Sdf.ValueTypeNames.Color3f,
    "emissionScale": Sdf.ValueTypeNames.Float,
    "blackbodyScale": Sdf.ValueTypeNames.Float,
    "temperatureScale": Sdf.ValueTypeNames.Float,
    "anisotropy": Sdf.ValueTypeNames.Float,
    "densityField": Sdf.ValueTypeNames.String,
    "temperatureField": Sdf.ValueTypeNames.String,
    "emissionField": Sdf.ValueTypeNames.String,
    "colorField": Sdf.ValueTypeNames.String,
}


def volume(stage: Usd.Stage, path: str, fields: dict[str, str | dict], *,
           translate=(0.0, 0.0, 0.0), extent=None) -> UsdVol.Volume:
    """A Volume with `field:<name>` -> an OpenVDBAsset child. A field is a file path (the
    grid is named like the field) or a dict of OpenVDBAsset attributes (filePath,
    fieldName, fieldIndex, fieldDataType; filePath may be {time: path})."""
    vol = UsdVol.Volume.Define(stage, path)
    if any(translate):
        vol.AddTranslateOp().Set(Gf.Vec3d(*translate))
    if extent is not None:
        vol.CreateExtentAttr([Gf.Vec3f(*extent[0]), Gf.Vec3f(*extent[1])])
    for name, spec in fields.items():
        if isinstance(spec, (str, Path)):
            spec = {"filePath": str(spec), "fieldName": name}
        asset = UsdVol.OpenVDBAsset.Define(stage, f"{path}/{name.replace('.', '_')}")
        file_path = spec.get("filePath")
        if isinstance(file_path, dict):
            attr = asset.CreateFilePathAttr()
            for time, value in file_path.items():
                attr.Set(Sdf.AssetPath(str(value)), time)
        elif file_path is not None:
            asset.CreateFilePathAttr(Sdf.AssetPath(str(file_path)))
        if "fieldName" in spec:
            asset.CreateFieldNameAttr(spec["fieldName"])
        if "fieldIndex" in spec:
            asset.CreateFieldIndexAttr(int(spec["fieldIndex"]))
        if "fieldDataType" in spec:
            asset.CreateFieldDataTypeAttr(spec["fieldDataType"])
        vol.CreateFieldRelationship(name, asset.GetPath())
    return vol


def volume_material(stage: Usd.Stage, path: str, **inputs) -> UsdShade.Material:
    material = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/Volume")
    shader.CreateIdAttr("TesseraVolume")
    for name, value in inputs.items():
        shader.CreateInput(name, INPUT_TYPES[name]).Set(value)
    material.CreateVolumeOutput().ConnectToSource(shader.ConnectableAPI(), "volume")
    return material


DEFAULT = Usd.TimeCode.Default()
# The vector grids the tests' stages name (a recorded grid is otherwise a scalar one).
VECTOR_GRIDS = {"Cd": "vec3", "tint": "vec3"}


def populate(stage: Usd.Stage, time=DEFAULT, color: ColorManager | None = None,
             loader=None, file: str = "test.usda"):
    """A StageDelegate over a RecordingSink (grids recorded, or loaded by `loader`)."""

    def sink():
        return RecordingSink(loader=loader, value_types=VECTOR_GRIDS)

    delegate = StageDelegate(stage, file, color or ColorManager("lin_rec709_scene"),
                             DelegateOptions(), sink)
    return delegate, delegate.populate(time)


def messages(delegate) -> list[str]:
    return [str(p) for p in delegate.problems]


def box_density(shape=(16, 16, 16), value: float = 1.0) -> np.ndarray:
    return np.full(shape, value, dtype=np.float32)
