"""Stages without lights: `tessera render` warns, naming the stage, and renders black;
`--default-lights` lights them with the rig docs/lights.md gives (a white dome of
radiance 0.5 and a normalized key of illuminance pi, 45 degrees above the horizon and
45 degrees left of the front), checked on a 0.18 grey Lambertian card facing the key
against the rig's analytic radiance."""

import math

import numpy as np
import pytest
from stagekit import bind, new_stage, populate, preview_material, render_settings

from tessera.renderer._usd import Gf, UsdGeom, UsdLux
from tessera.renderer.cli.main import main
from tessera.renderer.errors import ExitCode
from tessera.renderer.output import read_exr

GREY = 0.18
PIXELS = 8
# Towards the key, as docs/lights.md states it for each up axis.
TOWARDS_KEY = {"Y": (-0.5, math.sqrt(0.5), 0.5), "Z": (-0.5, -0.5, math.sqrt(0.5))}


def _frame(normal):
    """Two unit vectors completing `normal` to a right-handed basis (u x v = normal)."""
    n = np.asarray(normal, dtype=np.float64)
    u = np.cross((0.0, 0.0, 1.0) if abs(n[2]) < 0.9 else (1.0, 0.0, 0.0), n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _card_stage(tmp_path, up_axis, facing):
    """A 0.18 grey Lambertian card facing `facing`, seen head-on by an orthographic
    camera that sees nothing but the card."""
    path = tmp_path / f"card_{up_axis}.usda"
    stage = new_stage(path, up_axis=up_axis)
    u, v = _frame(facing)
    corners = [-u - v, u - v, u + v, -u + v]  # counter-clockwise seen from the front
    card = UsdGeom.Mesh.Define(stage, "/World/Card")
    card.CreatePointsAttr([Gf.Vec3f(*map(float, c)) for c in corners])
    card.CreateFaceVertexCountsAttr([4])
    card.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    card.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    bind(card.GetPrim(), preview_material(
        stage, "/Looks/Grey", diffuseColor=(GREY, GREY, GREY), useSpecularWorkflow=1,
        specularColor=(0.0, 0.0, 0.0), roughness=1.0))
    cam = UsdGeom.Camera.Define(stage, "/Camera")
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    cam.CreateHorizontalApertureAttr(5.0)  # half a unit: well inside the 2-unit card
    cam.CreateVerticalApertureAttr(5.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 100.0))
    xform = np.eye(4)
    xform[:3, :3] = [u, v, facing]  # the camera looks along its -Z, at the card's front
    xform[3, :3] = 5.0 * np.asarray(facing)
    cam.AddTransformOp().Set(Gf.Matrix4d(xform.tolist()))
    settings = render_settings(stage, resolution=(PIXELS, PIXELS), samples=64, maxDepth=2,
                               products=[("P", str(tmp_path / f"card_{up_axis}.exr"),
                                          [("color", "color", "color4f")])])
    settings.CreateRenderingColorSpaceAttr("lin_rec709_scene")
    stage.GetRootLayer().Save()
    return path


def _render(capsys, path, *options):
    code = main(["render", str(path), *options])
    err = capsys.readouterr().err
    spec, pixels = read_exr(path.with_suffix(".exr"))
    names = list(spec.channelnames)
    return code, err, pixels[..., [names.index(c) for c in "RGB"]].astype(np.float64)


def test_a_stage_without_lights_warns_naming_the_stage_and_renders_black(capsys, tmp_path):
    path = _card_stage(tmp_path, "Y", TOWARDS_KEY["Y"])
    code, err, rgb = _render(capsys, path)
    assert code == ExitCode.OK
    [warning] = [line for line in err.splitlines() if "no light" in line]
    assert str(path) in warning and "--default-lights" in warning
    assert np.all(rgb == 0.0)


@pytest.mark.parametrize("up_axis", ["Y", "Z"])
def test_default_lights_give_a_grey_card_facing_the_key_the_rigs_radiance(capsys, tmp_path,
                                                                          up_axis):
    """Outgoing radiance rho / pi x (E_key + E_dome). The dome is constant over the whole
    sphere, so the card's open side sees a hemisphere of it: E_dome = pi x 0.5. The key is
    normalized with the sun's 0.53 degree angle: the core spreads its illuminance pi over
    the cone's solid angle 2 pi (1 - cos a), which gives E_key = pi (1 + cos a) / 2 at
    normal incidence (as test_normalized_distant_light_with_an_angle_... checks). The key
    is exact up to float rounding; the dome is a Monte Carlo estimate, so the tolerance is
    4 standard errors of the mean over the pixels (independent estimates)."""
    path = _card_stage(tmp_path, up_axis, TOWARDS_KEY[up_axis])
    code, err, rgb = _render(capsys, path, "--default-lights")
    assert code == ExitCode.OK
    assert "default light rig" in err and str(path) in err
    half_angle = math.radians(0.53 / 2)
    expected = GREY / math.pi * (math.pi * (1 + math.cos(half_angle)) / 2 + math.pi * 0.5)
    assert 0.18 <= expected <= 0.5  # the level docs/cli.md and docs/lights.md promise
    for channel in range(3):  # a white rig: the same in R, G and B
        values = rgb[..., channel]
        sem = values.std(ddof=1) / math.sqrt(values.size)
        assert abs(values.mean() - expected) <= 4 * sem + 1e-5 * expected, (
            values.mean(), expected, sem)
        assert sem < 0.02 * expected  # the test has power: 2% of the level


def test_default_lights_leave_a_stage_with_its_own_light_alone():
    stage = new_stage()
    UsdLux.SphereLight.Define(stage, "/Bulb")
    delegate, sink = populate(stage, default_lights=True)
    assert [light.kind for light in sink.lights] == ["sphere"]
    assert not any("no light" in p.message for p in delegate.problems)


def _sphere_light(stage):
    UsdLux.SphereLight.Define(stage, "/Bulb")


def _emissive_card(stage):
    from stagekit import quad

    card = quad(stage, "/Card")
    bind(card.GetPrim(), preview_material(stage, "/Looks/Glow", emissiveColor=(1.0, 1.0, 1.0)))


def _instanced_light(stage):
    instancer = UsdGeom.PointInstancer.Define(stage, "/Bulbs")
    bulb = UsdLux.SphereLight.Define(stage, "/Bulbs/Protos/Bulb")
    instancer.CreatePrototypesRel().SetTargets([bulb.GetPath()])
    instancer.CreateProtoIndicesAttr([0, 0])
    instancer.CreatePositionsAttr([Gf.Vec3f(0, 0, 0), Gf.Vec3f(1, 0, 0)])


def _grey_card(stage):
    from stagekit import quad

    card = quad(stage, "/Card")
    bind(card.GetPrim(), preview_material(stage, "/Looks/Grey"))


@pytest.mark.parametrize("build, lit", [
    (_sphere_light, True), (_emissive_card, True), (_instanced_light, True),
    (_grey_card, False)])
def test_a_stage_counts_as_lit_by_a_usdlux_light_an_emissive_material_or_instanced_lights(
        build, lit):
    stage = new_stage()
    build(stage)
    delegate, sink = populate(stage)
    assert any("has no light" in p.message for p in delegate.problems) is not lit
    assert len(sink.lights) == {_sphere_light: 1, _instanced_light: 2}.get(build, 0)
