"""UsdLux lights rendered through the whole pipeline (USD -> delegate -> core -> EXR) on a
white Lambertian plane, against the analytic radiance of docs/lights.md.

The plane has reflectance rho (UsdPreviewSurface, specular workflow with no specular),
the camera is orthographic, looks straight down at a small patch below the light, and the
rendering space is lin_rec709 so white light stays (1, 1, 1). The reflected radiance is
rho / pi x E, E the irradiance the light gives at the patch.

Delta lights (an angle-0 DistantLight, a point SphereLight) have no variance: their
tolerance is float rounding. Area lights are Monte Carlo estimates: the tolerance is 4
standard errors of the mean over the patch's pixels (each pixel an independent estimate),
i.e. a false failure rate below 1e-4.
"""

import math

import numpy as np
import pytest
from stagekit import bind, new_stage, preview_material, quad, render_settings

from tessera.renderer._usd import Gf, UsdGeom, UsdLux
from tessera.renderer.output import read_exr
from tessera.renderer.session import RenderOverrides, RenderSession

RHO = 0.8
PIXELS = 8


def _render(tmp_path, add_light, samples=64, patch=0.02):
    stage = new_stage(tmp_path / "light.usda")
    plane = quad(stage, "/World/Plane", size=200.0, y=0.0)
    bind(plane.GetPrim(), preview_material(
        stage, "/Looks/White", diffuseColor=(RHO, RHO, RHO), useSpecularWorkflow=1,
        specularColor=(0.0, 0.0, 0.0), roughness=1.0))
    cam = UsdGeom.Camera.Define(stage, "/Camera")
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    # Orthographic apertures are in tenths of a scene unit: the view is `patch` wide.
    cam.CreateHorizontalApertureAttr(patch * 10)
    cam.CreateVerticalApertureAttr(patch * 10)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.001, 100.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0.05, 0))
    cam.AddRotateXOp().Set(-90.0)  # look down -Y
    add_light(stage)
    settings = render_settings(stage, resolution=(PIXELS, PIXELS), samples=samples, maxDepth=1,
                               products=[("P", str(tmp_path / "out.exr"),
                                          [("color", "color", "color4f")])])
    settings.CreateRenderingColorSpaceAttr("lin_rec709_scene")
    stage.GetRootLayer().Save()
    with RenderSession(tmp_path / "light.usda") as session:
        result = session.render_frame(1)
    assert result.stats.errors == []
    spec, pixels = read_exr(result.outputs[0])
    return pixels[..., list(spec.channelnames).index("G")]


def _check(values, expected, delta=False):
    mean = float(values.mean())
    if delta:
        assert mean == pytest.approx(expected, rel=1e-4)
        return
    sem = float(values.std(ddof=1)) / math.sqrt(values.size)
    assert abs(mean - expected) <= 4 * sem + 1e-3 * expected, (mean, expected, sem)


def _down(light, height):
    light.AddTranslateOp().Set(Gf.Vec3d(0, height, 0))
    light.AddRotateXOp().Set(-90.0)  # -Z (the emitting side) faces down


def test_distant_light_delta_irradiance_is_its_intensity(tmp_path):
    def light(stage):
        sun = UsdLux.DistantLight.Define(stage, "/Sun")
        sun.CreateIntensityAttr(math.pi)
        sun.CreateAngleAttr(0.0)
        _down(sun, 10)

    _check(_render(tmp_path, light), RHO * math.pi / math.pi, delta=True)


def test_distant_light_tilted_follows_the_cosine(tmp_path):
    def light(stage):
        sun = UsdLux.DistantLight.Define(stage, "/Sun")
        sun.CreateIntensityAttr(2.0)
        sun.CreateAngleAttr(0.0)
        sun.AddRotateXOp().Set(-60.0)

    # -Z rotated -60 degrees about X points 60 degrees below the horizon: cos = sin(60).
    _check(_render(tmp_path, light), RHO / math.pi * 2.0 * math.sin(math.radians(60)), delta=True)


def test_normalized_distant_light_with_an_angle_gives_its_intensity_as_illuminance(tmp_path):
    def light(stage):
        sun = UsdLux.DistantLight.Define(stage, "/Sun")
        sun.CreateIntensityAttr(3.0)
        sun.CreateAngleAttr(5.0)
        sun.CreateNormalizeAttr(True)
        _down(sun, 10)

    # Illuminance 3 at normal incidence (the 2.5 degree cone's cosine falloff is < 1e-3).
    expected = RHO / math.pi * 3.0 * (1 + math.cos(math.radians(2.5))) / 2
    _check(_render(tmp_path, light), expected)


def test_point_sphere_light_has_the_far_field_intensity_of_its_sphere(tmp_path):
    def light(stage):
        bulb = UsdLux.SphereLight.Define(stage, "/Bulb")
        bulb.CreateIntensityAttr(50.0)
        bulb.CreateRadiusAttr(0.2)
        bulb.CreateTreatAsPointAttr(True)
        _down(bulb, 2.0)

    # I = L pi r^2; E = I / d^2.
    _check(_render(tmp_path, light), RHO / math.pi * 50.0 * math.pi * 0.2 ** 2 / 4.0, delta=True)


def test_sphere_light_irradiance_is_pi_l_sin2_of_its_half_angle(tmp_path):
    def light(stage):
        bulb = UsdLux.SphereLight.Define(stage, "/Bulb")
        bulb.CreateIntensityAttr(10.0)
        bulb.CreateRadiusAttr(0.5)
        _down(bulb, 2.0)

    _check(_render(tmp_path, light), RHO / math.pi * math.pi * 10.0 * (0.5 / 2.0) ** 2)


def _rect_irradiance(radiance, width, height, d):
    """Irradiance below the center of a Lambertian rectangle at distance d (four
    corner-aligned rectangles of the standard form factor)."""
    a, b = width / 2, height / 2

    def corner(a, b):
        ra, rb = math.hypot(a, d), math.hypot(b, d)
        return 0.5 * (a / ra * math.atan(b / ra) + b / rb * math.atan(a / rb)) / math.pi

    return 4 * corner(a, b) * math.pi * radiance


def test_rect_light_matches_the_form_factor(tmp_path):
    def light(stage):
        panel = UsdLux.RectLight.Define(stage, "/Panel")
        panel.CreateIntensityAttr(5.0)
        panel.CreateWidthAttr(2.0)
        panel.CreateHeightAttr(1.0)
        _down(panel, 1.5)

    _check(_render(tmp_path, light), RHO / math.pi * _rect_irradiance(5.0, 2.0, 1.0, 1.5))


def test_normalized_rect_light_power_does_not_depend_on_its_size(tmp_path):
    def small(stage):
        panel = UsdLux.RectLight.Define(stage, "/Panel")
        panel.CreateIntensityAttr(4.0)
        panel.CreateNormalizeAttr(True)
        panel.CreateWidthAttr(0.5)
        panel.CreateHeightAttr(0.5)
        _down(panel, 1.0)

    # Normalized: radiance 4 / area.
    area = 0.25
    _check(_render(tmp_path, small), RHO / math.pi * _rect_irradiance(4.0 / area, 0.5, 0.5, 1.0))


def test_disk_light_irradiance(tmp_path):
    def light(stage):
        disk = UsdLux.DiskLight.Define(stage, "/Disk")
        disk.CreateIntensityAttr(6.0)
        disk.CreateRadiusAttr(0.75)
        _down(disk, 1.0)

    # E = pi L r^2 / (r^2 + d^2)
    _check(_render(tmp_path, light), RHO / math.pi * math.pi * 6.0 * 0.5625 / (0.5625 + 1.0))


def test_dome_light_irradiance_is_pi_times_its_radiance(tmp_path):
    def light(stage):
        dome = UsdLux.DomeLight.Define(stage, "/Dome")
        dome.CreateIntensityAttr(0.5)
        dome.CreateColorAttr((1.0, 1.0, 1.0))

    # A one-sided plane sees the upper hemisphere: E = pi L, radiance rho L.
    _check(_render(tmp_path, light, samples=128), RHO * 0.5)


def test_exposure_and_color_temperature_scale_the_light(tmp_path):
    def light(stage):
        sun = UsdLux.DistantLight.Define(stage, "/Sun")
        sun.CreateIntensityAttr(1.0)
        sun.CreateExposureAttr(2.0)
        sun.CreateAngleAttr(0.0)
        sun.CreateEnableColorTemperatureAttr(True)
        sun.CreateColorTemperatureAttr(4000.0)
        _down(sun, 10)

    tint = UsdLux.BlackbodyTemperatureAsRgb(4000.0)
    _check(_render(tmp_path, light), RHO / math.pi * 4.0 * tint[1], delta=True)


def test_the_cornell_rect_light_variant_matches_its_emissive_quad(tmp_path):
    """examples/cornell_box.usda lights the box with an emissive quad or, in its
    `rectLight` variant, with an equivalent UsdLux RectLight (same radiance, size and
    place). The two renders must agree within their Monte Carlo error: the per-pixel
    difference has mean 0, tested against 4 standard errors of that difference."""
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "cornell_box.usda"
    variant = tmp_path / "rect.usda"
    variant.write_text(
        "#usda 1.0\n"
        f"(\n    subLayers = [@{example}@]\n    renderSettingsPrimPath = \"/Render/Settings\"\n)\n"
        'over "World" (variants = { string lighting = "rectLight" }) {}\n')
    images = []
    for path in (example, variant):
        with RenderSession(path, RenderOverrides(
                resolution=(48, 48), samples=16,
                output_paths=[str(tmp_path / f"{path.stem}.exr")])) as session:
            result = session.render_frame(1)
        spec, px = read_exr(result.outputs[0])
        g = px[..., list(spec.channelnames).index("G")]
        images.append(g.astype(np.float64))
    difference = images[0] - images[1]
    sem = difference.std(ddof=1) / math.sqrt(difference.size)
    assert abs(difference.mean()) <= 4 * sem, (difference.mean(), sem, images[0].mean())
    assert sem < 0.01 * images[0].mean()  # the test has power: 1% of the image's level


def _bulb_instancer(stage, positions, scales, orientations, invisible=()):
    """A PointInstancer (moved by (0.2, 1, 0)) of one SphereLight prototype (radius 0.1,
    intensity 40, itself moved up 0.5 inside the prototype)."""
    instancer = UsdGeom.PointInstancer.Define(stage, "/World/Bulbs")
    instancer.AddTranslateOp().Set(Gf.Vec3d(0.2, 1.0, 0.0))
    bulb = UsdLux.SphereLight.Define(stage, "/World/Bulbs/Protos/Bulb")
    bulb.CreateIntensityAttr(40.0)
    bulb.CreateRadiusAttr(0.1)
    bulb.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.5, 0.0))
    instancer.CreatePrototypesRel().SetTargets([bulb.GetPath()])
    instancer.CreateProtoIndicesAttr([0] * len(positions))
    instancer.CreatePositionsAttr([Gf.Vec3f(*p) for p in positions])
    instancer.CreateScalesAttr([Gf.Vec3f(s, s, s) for s in scales])
    instancer.CreateOrientationsAttr([Gf.Quath(*q) for q in orientations])
    if invisible:
        instancer.CreateInvisibleIdsAttr(list(invisible))
    return instancer


def test_point_instanced_sphere_lights_add_up_at_their_instance_transforms(tmp_path):
    """Each instance is the prototype's light at the instance's transform: its center at
    T + position + orientation(scale x (0, 0.5, 0)), its radius 0.1 x scale. A sphere of
    radiance L wholly above the plane gives E = pi L (r / d)^2 cos(theta) at the patch,
    exactly; the instances' irradiances add up. The invisible instance gives nothing."""
    positions = [(0.0, 1.0, 0.0), (1.0, 0.5, 0.5), (-0.5, 2.0, -1.0), (0.0, 0.2, 0.0)]
    scales = [1.0, 2.0, 1.5, 1.0]
    half = math.sqrt(0.5)
    # Identity, identity, 90 degrees about +Z (turns +Y into -X), identity; (w, x, y, z).
    orientations = [(1, 0, 0, 0), (1, 0, 0, 0), (half, 0, 0, half), (1, 0, 0, 0)]
    offsets = [np.array([0.0, 0.5, 0.0]), np.array([0.0, 0.5, 0.0]),
               np.array([-0.5, 0.0, 0.0]), np.array([0.0, 0.5, 0.0])]

    def light(stage):
        _bulb_instancer(stage, positions, scales, orientations, invisible=[3])

    irradiance = 0.0
    for position, scale, offset in list(zip(positions, scales, offsets))[:3]:
        center = np.array([0.2, 1.0, 0.0]) + np.array(position) + scale * offset
        d = float(np.linalg.norm(center))
        irradiance += math.pi * 40.0 * (0.1 * scale / d) ** 2 * center[1] / d
    _check(_render(tmp_path, light, samples=128), RHO / math.pi * irradiance)


def test_instanced_lights_follow_their_instancer_between_frames():
    """Moved instances move their lights in place (set_light), without a rebuild."""
    from stagekit import populate

    from tessera.renderer._usd import Usd

    stage = new_stage()
    instancer = _bulb_instancer(stage, [(0, 0, 0), (1, 0, 0)], [1, 1], [(1, 0, 0, 0)] * 2)
    instancer.GetPositionsAttr().Set([Gf.Vec3f(0, 0, 0), Gf.Vec3f(1, 0, 0)], 1.0)
    instancer.GetPositionsAttr().Set([Gf.Vec3f(0, 3, 0), Gf.Vec3f(1, 0, 2)], 2.0)
    delegate, sink = populate(stage, time=Usd.TimeCode(1.0))
    assert [light.xform[3, :3].tolist() for light in sink.lights] == [
        [0.2, 1.5, 0.0], [1.2, 1.5, 0.0]]
    stats = delegate.update(Usd.TimeCode(2.0))
    assert not stats.rebuilt and stats.lights_updated == 2 and stats.instances_moved == 0
    assert [light.xform[3, :3].tolist() for light in sink.lights] == [
        [0.2, 4.5, 0.0], [1.2, 1.5, 2.0]]
    assert all(light.kind == "sphere" and light.radius == pytest.approx(0.1) for light in sink.lights)
