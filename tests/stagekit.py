"""Helpers that build small USD stages by code for the scene-layer tests.

Imported by the conftest.py of tests/delegate, tests/settings, tests/color, tests/output
and tests/cli (which put this folder on sys.path).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
from recording_sink import RecordingSink

from tessera.renderer._usd import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.scene import StageDelegate
from tessera.renderer.delegate.sync import DelegateOptions

DEFAULT = Usd.TimeCode.Default()
# Linear Rec.709 to ACEScg (AP1), Bradford-adapted from D65 to the ACES white, as the ACES
# documentation publishes it: ap1 = REC709_TO_ACESCG @ rec709. The scene-layer tests check
# colour conversion against it, not against the ColorManager the code itself uses.
REC709_TO_ACESCG = np.array([[0.61309732, 0.33952285, 0.04737928],
                             [0.07019422, 0.91635557, 0.01345259],
                             [0.02061560, 0.10956983, 0.86981512]])
# What REC709_TO_ACESCG's eight significant digits leave to float32 arithmetic.
ACESCG_TOLERANCE = 1e-5


def new_stage(path: Path | None = None, up_axis: str = "Y") -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path)) if path else Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, up_axis)
    return stage


def quad(stage: Usd.Stage, path: str, size: float = 1.0, y: float = 0.0,
         facing_up: bool = True) -> UsdGeom.Mesh:
    """A square in the XZ plane at height y, facing +Y (or -Y)."""
    h = size / 2
    pts = [(-h, y, h), (h, y, h), (h, y, -h), (-h, y, -h)]
    if not facing_up:
        pts = pts[::-1]
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(pts)
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    return mesh


def mesh(stage: Usd.Stage, path: str, points, counts, indices,
         scheme: str = "none") -> UsdGeom.Mesh:
    m = UsdGeom.Mesh.Define(stage, path)
    m.CreatePointsAttr([tuple(map(float, p)) for p in points])
    m.CreateFaceVertexCountsAttr(list(counts))
    m.CreateFaceVertexIndicesAttr(list(indices))
    m.CreateSubdivisionSchemeAttr(scheme)
    return m


def preview_material(stage: Usd.Stage, path: str, **inputs) -> UsdShade.Material:
    """A Material with a UsdPreviewSurface; inputs by USD name (diffuseColor=...)."""
    material = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    types = {
        "diffuseColor": Sdf.ValueTypeNames.Color3f, "emissiveColor": Sdf.ValueTypeNames.Color3f,
        "specularColor": Sdf.ValueTypeNames.Color3f, "useSpecularWorkflow": Sdf.ValueTypeNames.Int,
        "normal": Sdf.ValueTypeNames.Normal3f,
    }
    for name, value in inputs.items():
        shader.CreateInput(name, types.get(name, Sdf.ValueTypeNames.Float)).Set(value)
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material


def bind(prim: Usd.Prim, material: UsdShade.Material, purpose: str = "") -> None:
    api = UsdShade.MaterialBindingAPI.Apply(prim)
    api.Bind(material, UsdShade.Tokens.weakerThanDescendants,
             purpose or UsdShade.Tokens.allPurpose)


def camera(stage: Usd.Stage, path: str = "/Camera", z: float = 5.0, **attrs) -> UsdGeom.Camera:
    cam = UsdGeom.Camera.Define(stage, path)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, z))
    for name, value in attrs.items():
        cam.GetPrim().GetAttribute(name).Set(value)
    return cam


def render_settings(stage: Usd.Stage, path: str = "/Render/Settings", *,
                    resolution=(32, 24), camera_path: str | None = "/Camera",
                    products: Iterable[tuple[str, str, list[tuple[str, str, str]]]] = (),
                    **tessera) -> UsdRender.Settings:
    """RenderSettings with products [(prim name, productName, [(var name, sourceName,
    dataType)])] and tessera:* attributes by keyword (samples=4 -> tessera:samples)."""
    settings = UsdRender.Settings.Define(stage, path)
    settings.CreateResolutionAttr(Gf.Vec2i(*resolution))
    if camera_path:
        settings.CreateCameraRel().SetTargets([camera_path])
    root = path.rsplit("/", 1)[0] or "/"
    for product_name, file_name, vars_ in products:
        product = UsdRender.Product.Define(stage, f"{root}/{product_name}")
        product.CreateProductNameAttr(file_name)
        targets = []
        for var_name, source, data_type in vars_:
            var = UsdRender.Var.Define(stage, f"{root}/Vars/{var_name}")
            var.CreateSourceNameAttr(source)
            var.CreateDataTypeAttr(data_type)
            targets.append(var.GetPath())
        product.CreateOrderedVarsRel().SetTargets(targets)
        settings.CreateProductsRel().AddTarget(product.GetPath())
    for key, value in tessera.items():
        name = "tessera:" + key
        settings.GetPrim().GetAttribute(name).Set(value)
    return settings


def populate(stage: Usd.Stage, time=DEFAULT, color: ColorManager | None = None,
             file: str = "test.usda", **options) -> tuple[StageDelegate, RecordingSink]:
    delegate = StageDelegate(stage, file, color or ColorManager("lin_rec709_scene"),
                             DelegateOptions(**options), RecordingSink)
    sink = delegate.populate(time)
    return delegate, sink


def world_points(sink: RecordingSink, instance: int) -> np.ndarray:
    """The points of an instance's geometry in world space."""
    record = sink.instances[instance]
    pts = sink.meshes[record.geometry].points.astype(np.float64)
    homo = np.hstack([pts, np.ones((len(pts), 1))])
    return (homo @ record.xform)[:, :3]


def cornell_like(stage: Usd.Stage) -> None:
    """A small closed scene: a floor, a sphere, a rect light and a camera."""
    quad(stage, "/World/Floor", size=4.0, y=-1.0)
    UsdGeom.Sphere.Define(stage, "/World/Ball").CreateRadiusAttr(0.5)
    light = UsdLux.RectLight.Define(stage, "/World/Light")
    light.CreateIntensityAttr(20.0)
    light.AddTranslateOp().Set(Gf.Vec3d(0, 2, 0))
    light.AddRotateXOp().Set(-90.0)
    camera(stage, "/Camera", z=5.0)
