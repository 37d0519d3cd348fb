"""UsdLux `inputs:texture:file` on DomeLight and RectLight through the delegate
(renderer/delegate/light_textures.py): files read through Ar (usdz members included),
colour converted into the rendering space, dome formats converted to lat-long with the
orientation docs/lights.md states, bad files warned about (the light keeps its constant
colour), time-sampled paths re-read per frame, DomeLight_1's poleAxis."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from stagekit import new_stage, populate

from tessera.renderer._usd import Sdf, Usd, UsdLux
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate import light_textures as lt
from tessera.renderer.delegate.lights import POLE_Z


def write_image(path: Path, rgb: np.ndarray, fmt=oiio.FLOAT, **attrs) -> Path:
    h, w, c = rgb.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    for k, v in attrs.items():
        spec.attribute(k, v)
    out = oiio.ImageOutput.create(str(path))
    assert out is not None, oiio.geterror()
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(rgb if fmt == oiio.FLOAT else np.clip(rgb * 255 + 0.5, 0, 255).astype(np.uint8))
    out.close()
    return path


def latlong_direction(s, t):
    """UsdLux / OpenEXR: top +Y, longitude +pi at s = 0, longitude 0 = +Z, pi/2 = +X."""
    lat, lon = math.pi / 2 - math.pi * t, math.pi - 2 * math.pi * s
    return np.array([math.cos(lat) * math.sin(lon), math.sin(lat), math.cos(lat) * math.cos(lon)])


def sample_latlong(img, d):
    """The nearest texel of a lat-long map in direction d."""
    h, w = img.shape[:2]
    x, y = lt.latlong_pixel(d, w, h)
    return img[min(int(y), h - 1), min(int(x), w - 1)]


def dome_stage(tmp_path, file, fmt=None, up_axis="Y", schema=UsdLux.DomeLight):
    stage = new_stage(up_axis=up_axis)
    light = schema.Define(stage, "/Dome")
    if file is not None:
        light.CreateTextureFileAttr(Sdf.AssetPath(str(file)))
    if fmt:
        light.CreateTextureFormatAttr(fmt)
    return stage


def one_light(stage, color=None):
    delegate, sink = populate(stage, color=color or ColorManager("lin_rec709_scene"))
    [light] = sink.lights
    return light, delegate


# -- reading and colour -----------------------------------------------------------------

def test_latlong_exr_reaches_the_core_as_authored_in_a_linear_rec709_rendering_space(tmp_path):
    img = np.random.default_rng(0).random((16, 32, 3), dtype=np.float32)
    file = write_image(tmp_path / "env.exr", img)
    light, delegate = one_light(dome_stage(tmp_path, file, "latlong"))
    np.testing.assert_array_equal(light.texture, img)
    assert light.kind == "dome" and light.radiance == pytest.approx((1, 1, 1))
    assert not [p for p in delegate.problems if "texture" in p.message]


def test_linear_texels_are_converted_into_the_rendering_space(tmp_path):
    img = np.random.default_rng(1).random((8, 16, 3), dtype=np.float32)
    file = write_image(tmp_path / "env.exr", img)
    color = ColorManager("lin_ap1_scene")
    light, _ = one_light(dome_stage(tmp_path, file, "latlong"), color)
    np.testing.assert_allclose(light.texture, color.array_to_rendering(img, "lin_rec709_scene"), rtol=1e-6)
    assert not np.allclose(light.texture, img, rtol=1e-3)


def test_8bit_png_is_decoded_from_srgb(tmp_path):
    img = np.full((8, 16, 3), 0.5, np.float32)
    file = write_image(tmp_path / "env.png", img, fmt=oiio.UINT8)
    light, _ = one_light(dome_stage(tmp_path, file, "latlong"))
    v = 128 / 255
    srgb_decoded = ((v + 0.055) / 1.055) ** 2.4
    np.testing.assert_allclose(light.texture, srgb_decoded, rtol=2e-3)


def test_attribute_color_space_metadata_wins(tmp_path):
    img = np.full((8, 16, 3), 0.5, np.float32)
    file = write_image(tmp_path / "env.exr", img)
    stage = dome_stage(tmp_path, file, "latlong")
    stage.GetPrimAtPath("/Dome").GetAttribute("inputs:texture:file").SetColorSpace("raw")
    light, _ = one_light(stage, ColorManager("lin_ap1_scene"))
    np.testing.assert_array_equal(light.texture, img)


def test_rect_light_texture_is_read_as_is(tmp_path):
    img = np.random.default_rng(2).random((6, 10, 3), dtype=np.float32)
    file = write_image(tmp_path / "card.exr", img)
    stage = new_stage(tmp_path / "scene.usda")
    UsdLux.RectLight.Define(stage, "/Card").CreateTextureFileAttr(Sdf.AssetPath(str(file)))
    light, _ = one_light(stage)
    assert light.kind == "rect"
    np.testing.assert_array_equal(light.texture, img)


def test_usdz_member_is_read_through_the_asset_resolver(tmp_path):
    img = np.random.default_rng(3).random((8, 16, 3), dtype=np.float32)
    write_image(tmp_path / "env.exr", img)
    layer = tmp_path / "pkg.usda"
    stage = Usd.Stage.CreateNew(str(layer))
    UsdLux.DomeLight.Define(stage, "/Dome").CreateTextureFileAttr(Sdf.AssetPath("env.exr"))
    stage.GetRootLayer().Save()
    usdz = tmp_path / "pkg.usdz"
    with Sdf.ZipFileWriter.CreateNew(str(usdz)) as writer:
        writer.AddFile(str(layer), "pkg.usda")
        writer.AddFile(str(tmp_path / "env.exr"), "env.exr")
    (tmp_path / "env.exr").unlink()  # only the package's copy is left
    light, delegate = one_light(Usd.Stage.Open(str(usdz)))
    np.testing.assert_array_equal(light.texture, img)
    assert not [p for p in delegate.problems if "texture" in p.message]


# -- bad files ----------------------------------------------------------------------------

def test_missing_file_is_warned_and_the_dome_keeps_its_color(tmp_path):
    light, delegate = one_light(dome_stage(tmp_path, tmp_path / "nowhere.exr"))
    assert light.texture is None and light.radiance == pytest.approx((1, 1, 1))
    [problem] = [p for p in delegate.problems if "texture" in p.message]
    assert problem.prim == "/Dome" and "nowhere.exr" in problem.message
    assert "constant color" in problem.message


def test_corrupt_file_is_warned_and_the_dome_keeps_its_color(tmp_path):
    bad = tmp_path / "bad.exr"
    bad.write_bytes(b"not an exr at all" * 10)
    light, delegate = one_light(dome_stage(tmp_path, bad))
    assert light.texture is None
    [problem] = [p for p in delegate.problems if "texture" in p.message]
    assert problem.prim == "/Dome" and "bad.exr" in problem.message


def test_missing_rect_texture_is_warned(tmp_path):
    stage = new_stage(tmp_path / "scene.usda")
    UsdLux.RectLight.Define(stage, "/Card").CreateTextureFileAttr(Sdf.AssetPath("gone.png"))
    light, delegate = one_light(stage)
    assert light.texture is None
    assert any(p.prim == "/Card" and "gone.png" in p.message for p in delegate.problems)


# -- time -----------------------------------------------------------------------------------

def test_time_sampled_texture_file_is_read_per_frame(tmp_path):
    a = write_image(tmp_path / "a.exr", np.full((4, 8, 3), 1.0, np.float32))
    b = write_image(tmp_path / "b.exr", np.full((4, 8, 3), 2.0, np.float32))
    stage = new_stage(tmp_path / "scene.usda")
    attr = UsdLux.DomeLight.Define(stage, "/Dome").CreateTextureFileAttr()
    attr.Set(Sdf.AssetPath(str(a)), 1)
    attr.Set(Sdf.AssetPath(str(b)), 2)
    delegate, sink = populate(stage, time=Usd.TimeCode(1), color=ColorManager("lin_rec709_scene"))
    assert sink.lights[0].texture[0, 0, 0] == 1.0
    delegate.update(Usd.TimeCode(2))
    assert sink.lights[0].texture[0, 0, 0] == 2.0
    delegate.update(Usd.TimeCode(1))
    assert sink.lights[0].texture[0, 0, 0] == 1.0


# -- formats --------------------------------------------------------------------------------

def test_automatic_format_by_aspect_ratio():
    assert lt.automatic_format(64, 32) == "latlong"
    assert lt.automatic_format(48, 64) == "cubeMapVerticalCross"
    assert lt.automatic_format(32, 32) == "angular"
    assert lt.automatic_format(50, 40) == "latlong"


AXES = {"+X": (1, 0, 0), "-X": (-1, 0, 0), "+Y": (0, 1, 0), "-Y": (0, -1, 0), "+Z": (0, 0, 1), "-Z": (0, 0, -1)}


def ball_image(n, fmt):
    """A mirroredBall / angular image lit (value k+1 per axis) where each axis lands, by
    the documented view: orthographic camera at +Z looking down -Z, +Y up, +X right;
    mirroredBall radius sin(theta / 2), angular theta / pi, theta from +Z. Computed here
    from those two sentences, not from light_textures' own mapping."""
    img = np.zeros((n, n, 3), np.float32)
    for k, (name, d) in enumerate(AXES.items()):
        if name == "-Z":
            continue  # the rim: everywhere on it
        d = np.array(d, float)
        theta = math.acos(d[2])
        rho = math.sin(theta / 2) if fmt == "mirroredBall" else theta / math.pi
        az = math.atan2(d[1], d[0]) if theta > 0 else 0.0
        a, b = rho * math.cos(az), rho * math.sin(az)
        x, y = (a + 1) / 2 * n, (1 - b) / 2 * n
        i, j = int(np.clip(x, 0, n - 1)), int(np.clip(y, 0, n - 1))
        img[max(j - 2, 0):j + 3, max(i - 2, 0):i + 3] = k + 1
    return img


@pytest.mark.parametrize("fmt", ["mirroredBall", "angular"])
def test_ball_formats_map_the_axes(fmt):
    n = 64
    latlong = lt.to_latlong(ball_image(n, fmt), fmt)
    assert latlong.shape == (n, 2 * n, 3)
    for k, (name, d) in enumerate(AXES.items()):
        if name == "-Z":
            continue
        assert sample_latlong(latlong, np.array(d, float))[0] == pytest.approx(k + 1), name


def cross_image(face):
    """A vertical cross (3 x 4 faces) with each face filled by its own value: the layout
    docs/lights.md gives (+Y top; +X, +Z, -X; -Y; -Z)."""
    img = np.zeros((4 * face, 3 * face, 3), np.float32)
    layout = {"+Y": (1, 0), "+X": (0, 1), "+Z": (1, 1), "-X": (2, 1), "-Y": (1, 2), "-Z": (1, 3)}
    for k, name in enumerate(AXES):
        c, r = layout[name]
        img[r * face:(r + 1) * face, c * face:(c + 1) * face] = k + 1
    return img


def test_vertical_cross_maps_the_axes_and_its_faces_join():
    face = 16
    latlong = lt.to_latlong(cross_image(face), "cubeMapVerticalCross")
    assert latlong.shape == (2 * face, 4 * face, 3)
    for k, (name, d) in enumerate(AXES.items()):
        assert sample_latlong(latlong, np.array(d, float))[0] == pytest.approx(k + 1), name
    # Orientation within faces: a mark in the +Z face's top-left corner (towards +Y and,
    # seen from inside facing +Z, +X on the left) lands towards (+X, +Y, +Z).
    img = np.zeros((4 * face, 3 * face, 3), np.float32)
    img[face:face + 3, face:face + 3] = 9
    # the back face's (-Z, upside down) top-left corner: towards (+X, -Y, -Z)
    img[3 * face:3 * face + 3, face:face + 3] = 7
    latlong = lt.to_latlong(img, "cubeMapVerticalCross")
    front = np.array([0.8, 0.8, 1.0])
    assert sample_latlong(latlong, front / np.linalg.norm(front))[0] == 9
    back = np.array([0.8, -0.8, -1.0])
    assert sample_latlong(latlong, back / np.linalg.norm(back))[0] == 7
    # and nothing lands elsewhere: the marks' mirror images stay dark
    for d in ((-0.8, 0.8, 1.0), (0.8, -0.8, 1.0), (-0.8, -0.8, -1.0), (0.8, 0.8, -1.0)):
        d = np.array(d)
        assert sample_latlong(latlong, d / np.linalg.norm(d))[0] == 0, d


def test_dome_formats_through_the_delegate(tmp_path):
    n = 32
    file = write_image(tmp_path / "probe.exr", ball_image(n, "angular"))
    light, delegate = one_light(dome_stage(tmp_path, file))  # automatic: square = angular
    assert light.texture.shape == (n, 2 * n, 3)
    assert sample_latlong(light.texture, np.array([1.0, 0, 0]))[0] == pytest.approx(1)
    assert any("angular" in p.message for p in delegate.problems)


# -- orientation of the dome -------------------------------------------------------------

def test_dome_light_1_pole_axis(tmp_path):
    file = write_image(tmp_path / "env.exr", np.ones((4, 8, 3), np.float32))
    for up, pole, expected in (("Z", "scene", POLE_Z), ("Y", "scene", np.eye(4)), ("Y", "Z", POLE_Z),
                               ("Z", "Y", np.eye(4))):
        if not hasattr(UsdLux, "DomeLight_1"):
            pytest.skip("usd-core without DomeLight_1")
        stage = dome_stage(tmp_path, file, up_axis=up, schema=UsdLux.DomeLight_1)
        if pole != "scene":
            stage.GetPrimAtPath("/Dome").GetAttribute("poleAxis").Set(pole)
        light, _ = one_light(stage)
        np.testing.assert_allclose(light.xform, expected, err_msg=f"{up} {pole}")
    # Pole Z: the dome's top (+Y) goes to +Z and its longitude 0 (+Z) to -Y, as UsdLux says.
    np.testing.assert_allclose(np.array([0, 1.0, 0, 0]) @ POLE_Z, [0, 0, 1, 0])
    np.testing.assert_allclose(np.array([0, 0, 1.0, 0]) @ POLE_Z, [0, -1, 0, 0])
    # A plain DomeLight keeps +Y up on a Z-up stage.
    light, _ = one_light(dome_stage(tmp_path, file, up_axis="Z"))
    np.testing.assert_allclose(light.xform, np.eye(4))


def test_latlong_pixel_is_the_usdlux_convention():
    for s, t in ((0.25, 0.5), (0.5, 0.5), (0.1, 0.3), (0.9, 0.8)):
        x, y = lt.latlong_pixel(latlong_direction(s, t), 200, 100)
        assert (x / 200, y / 100) == pytest.approx((s, t))


# -- through the whole pipeline -------------------------------------------------------------

def _render_plane_under_dome(tmp_path, img, intensity=1.0):
    """A white (0.8) Lambertian plane facing +Y under a DomeLight with `img` as its
    lat-long map, rendered USD -> delegate -> core -> EXR in lin_rec709; the mean and the
    standard error of the plane's radiance (G)."""
    from stagekit import bind, preview_material, quad, render_settings

    from tessera.renderer._usd import Gf, UsdGeom
    from tessera.renderer.output import read_exr
    from tessera.renderer.session import RenderSession

    tmp_path.mkdir(parents=True, exist_ok=True)
    file = write_image(tmp_path / "env.exr", img)
    stage = new_stage(tmp_path / "dome.usda")
    plane = quad(stage, "/World/Plane", size=200.0, y=0.0)
    bind(plane.GetPrim(), preview_material(stage, "/Looks/White", diffuseColor=(0.8, 0.8, 0.8),
                                           useSpecularWorkflow=1, specularColor=(0.0, 0.0, 0.0), roughness=1.0))
    cam = UsdGeom.Camera.Define(stage, "/Camera")
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    cam.CreateHorizontalApertureAttr(0.2)
    cam.CreateVerticalApertureAttr(0.2)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.001, 100.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0.05, 0))
    cam.AddRotateXOp().Set(-90.0)
    dome = UsdLux.DomeLight.Define(stage, "/Dome")
    dome.CreateTextureFileAttr(Sdf.AssetPath(str(file)))
    dome.CreateTextureFormatAttr("latlong")
    dome.CreateIntensityAttr(intensity)
    settings = render_settings(stage, resolution=(8, 8), samples=64, maxDepth=1,
                               products=[("P", str(tmp_path / "out.exr"), [("color", "color", "color4f")])])
    settings.CreateRenderingColorSpaceAttr("lin_rec709_scene")
    stage.GetRootLayer().Save()
    with RenderSession(tmp_path / "dome.usda") as session:
        result = session.render_frame(1)
    assert result.stats.errors == []
    spec, pixels = read_exr(result.outputs[0])
    g = pixels[..., list(spec.channelnames).index("G")]
    return float(g.mean()), float(g.std(ddof=1) / math.sqrt(g.size))


def test_constant_map_through_usd_gives_the_furnace_value(tmp_path):
    mean, sem = _render_plane_under_dome(tmp_path, np.full((32, 64, 3), 0.5, np.float32), intensity=2.0)
    # Under a uniform dome of radiance L = 0.5 x 2 a Lambertian plane of albedo 0.8 reflects 0.8 L.
    assert abs(mean - 0.8) <= 5 * sem + 1e-3, (mean, sem)


def test_the_map_top_is_up_through_usd(tmp_path):
    """A bright cap in the map's top rows (UsdLux: +Y) lights the plane facing +Y; the
    same cap in the bottom rows (-Y, below the plane) does not."""
    top = np.full((32, 64, 3), 0.01, np.float32)
    top[:2] = 100.0
    up, _ = _render_plane_under_dome(tmp_path / "top", top)
    down, _ = _render_plane_under_dome(tmp_path / "bottom", top[::-1].copy())
    # The cap (theta < 11.25 degrees) gives E = 100 pi sin^2(11.25 deg) ~ 12, radiance ~3.
    assert up > 2.0 and down < 0.05, (up, down)
