"""UsdLux lights and UsdGeom cameras into core records, against the specifications."""

import math

import numpy as np
import pytest
from stagekit import ACESCG_TOLERANCE, DEFAULT, REC709_TO_ACESCG, new_stage, populate

from tessera.renderer._usd import Gf, UsdGeom, UsdLux
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.camera import CameraReader, conform_aperture


def _one_light(stage, color=None):
    delegate, sink = populate(stage, color=color)
    [light] = sink.lights
    return light


def test_radiance_is_color_times_intensity_times_two_to_the_exposure():
    stage = new_stage()
    light = UsdLux.SphereLight.Define(stage, "/L")
    light.CreateColorAttr((0.5, 1.0, 0.25))
    light.CreateIntensityAttr(3.0)
    light.CreateExposureAttr(2.0)
    desc = _one_light(stage)
    assert desc.radiance == pytest.approx((0.5 * 12, 1.0 * 12, 0.25 * 12))


def test_light_color_is_converted_into_the_rendering_space():
    stage = new_stage()
    UsdLux.RectLight.Define(stage, "/L").CreateColorAttr((1.0, 0.0, 0.0))
    color = ColorManager("lin_ap1_scene")
    desc = _one_light(stage, color)
    assert desc.radiance == pytest.approx(REC709_TO_ACESCG[:, 0], abs=ACESCG_TOLERANCE)


def test_color_temperature_tints_by_usd_blackbody_only_when_enabled():
    stage = new_stage()
    light = UsdLux.DiskLight.Define(stage, "/L")
    light.CreateColorTemperatureAttr(3000.0)
    assert _one_light(stage).radiance == pytest.approx((1, 1, 1))
    light.CreateEnableColorTemperatureAttr(True)
    desc = _one_light(stage)
    expected = UsdLux.BlackbodyTemperatureAsRgb(3000.0)
    assert desc.radiance == pytest.approx(tuple(expected), abs=1e-5)
    assert desc.radiance[0] > desc.radiance[1] > desc.radiance[2]


@pytest.mark.parametrize("schema, kind, attrs, expected", [
    (UsdLux.DistantLight, "distant", {"inputs:angle": 2.0}, {"angle": 2.0}),
    (UsdLux.SphereLight, "sphere", {"inputs:radius": 0.3, "treatAsPoint": True},
     {"radius": 0.3, "treat_as_point": True}),
    (UsdLux.RectLight, "rect", {"inputs:width": 2.0, "inputs:height": 3.0},
     {"width": 2.0, "height": 3.0}),
    (UsdLux.DiskLight, "disk", {"inputs:radius": 0.7}, {"radius": 0.7}),
    (UsdLux.CylinderLight, "cylinder", {"inputs:radius": 0.1, "inputs:length": 4.0},
     {"radius": 0.1, "length": 4.0}),
    (UsdLux.DomeLight, "dome", {}, {"camera_visible": True}),
])
def test_each_light_kind_passes_its_shape(schema, kind, attrs, expected):
    stage = new_stage()
    light = schema.Define(stage, "/L")
    for name, value in attrs.items():
        light.GetPrim().GetAttribute(name).Set(value)
    desc = _one_light(stage)
    assert desc.kind == kind
    for name, value in expected.items():
        assert getattr(desc, name) == pytest.approx(value)


def test_schema_fallbacks_apply_distant_light_intensity_is_50000():
    stage = new_stage()
    UsdLux.DistantLight.Define(stage, "/Sun")
    desc = _one_light(stage)
    assert desc.radiance == pytest.approx((50000.0,) * 3)
    assert desc.angle == pytest.approx(0.53)


def test_normalize_diffuse_specular_and_camera_visibility_pass_through():
    stage = new_stage()
    light = UsdLux.RectLight.Define(stage, "/L")
    light.CreateNormalizeAttr(True)
    light.CreateDiffuseAttr(0.5)
    light.CreateSpecularAttr(0.25)
    desc = _one_light(stage)
    assert desc.normalize and desc.diffuse == 0.5 and desc.specular == 0.25
    assert not desc.camera_visible
    light.GetPrim().GetAttribute("tessera:light:cameraVisible").Set(True)
    assert _one_light(stage).camera_visible


def test_light_transform_is_its_world_matrix_with_scale():
    stage = new_stage()
    group = UsdGeom.Xform.Define(stage, "/G")
    group.AddScaleOp().Set(Gf.Vec3f(2, 2, 2))
    light = UsdLux.RectLight.Define(stage, "/G/L")
    light.AddTranslateOp().Set(Gf.Vec3d(0, 3, 0))
    light.AddRotateXOp().Set(-90.0)
    desc = _one_light(stage)
    # Emits along its -Z, rotated to -Y; position scaled by the parent.
    emit = np.array([0, 0, -1, 0]) @ desc.xform
    assert np.allclose(emit[:3] / np.linalg.norm(emit[:3]), [0, -1, 0], atol=1e-6)
    assert np.allclose(desc.xform[3, :3], [0, 6, 0])
    assert np.linalg.norm(desc.xform[0, :3]) == pytest.approx(2.0)


@pytest.mark.parametrize("policy, expected", [
    ("expandAperture", (48.0, 24.0, 1.0)),  # image wider: grow the width to contain it
    ("cropAperture", (36.0, 18.0, 1.0)),  # or cut the height to fit inside it
    ("adjustApertureWidth", (48.0, 24.0, 1.0)),
    ("adjustApertureHeight", (36.0, 18.0, 1.0)),
    ("adjustPixelAspectRatio", (36.0, 24.0, 0.75)),
])
def test_conform_aperture_policies_match_camera_util(policy, expected):
    # A 3:2 aperture onto a 2:1 image.
    got = conform_aperture(36.0, 24.0, 200, 100, 1.0, policy)
    assert (got.horizontal_aperture, got.vertical_aperture, got.pixel_aspect) == pytest.approx(expected)


def test_expand_aperture_on_a_taller_image_grows_the_width():
    got = conform_aperture(36.0, 24.0, 100, 100, 1.0, "expandAperture")
    assert (got.horizontal_aperture, got.vertical_aperture) == pytest.approx((36.0, 36.0))
    # Non-square pixels count in the image aspect (width x pixelAspect / height).
    got = conform_aperture(36.0, 24.0, 100, 100, 2.0, "expandAperture")
    assert (got.horizontal_aperture, got.vertical_aperture) == pytest.approx((48.0, 24.0))


def test_camera_reads_lens_clipping_dof_and_orthographic():
    stage = new_stage()
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(24.0)
    cam.CreateHorizontalApertureOffsetAttr(1.5)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.5, 500.0))
    cam.CreateFStopAttr(2.8)
    cam.CreateFocusDistanceAttr(7.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(1, 2, 3))
    reader = CameraReader(cam.GetPrim())
    desc, pixel_aspect = reader.read(DEFAULT, 300, 200, 1.0, "expandAperture", False)
    assert desc.projection == "perspective" and pixel_aspect == 1.0
    assert (desc.focal_length, desc.horizontal_aperture, desc.vertical_aperture) == pytest.approx((35, 36, 24))
    assert desc.horizontal_aperture_offset == pytest.approx(1.5)
    assert (desc.near, desc.far, desc.f_stop, desc.focus_distance) == pytest.approx((0.5, 500, 2.8, 7))
    assert np.allclose(desc.xform[3, :3], [1, 2, 3])
    desc, _ = reader.read(DEFAULT, 300, 200, 1.0, "expandAperture", True)
    assert desc.f_stop == 0.0
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    desc, _ = reader.read(DEFAULT, 300, 200, 1.0, "expandAperture", False)
    assert desc.projection == "orthographic"


def test_projection_matrix_maps_the_aperture_corners_to_the_clip_cube_edges():
    stage = new_stage()
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(40.0)
    cam.CreateVerticalApertureAttr(20.0)
    desc, _ = CameraReader(cam.GetPrim()).read(DEFAULT, 200, 100, 1.0, "expandAperture", False)
    proj = desc.projection_matrix()
    # A point on the right edge of the frustum at depth 10: x = 10 * (20 / 50).
    p = np.array([10 * 20 / 50, 0, -10, 1]) @ proj
    assert p[0] / p[3] == pytest.approx(1.0)
    p = np.array([0, 10 * 10 / 50, -10, 1]) @ proj
    assert p[1] / p[3] == pytest.approx(1.0)
    assert math.isclose(desc.horizontal_aperture / desc.vertical_aperture, 2.0)
