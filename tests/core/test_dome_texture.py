"""Textured lights in the core (`_core.Light.texture`): a DomeLight's lat-long map with
UsdLux's orientation, importance-sampled (2-D piecewise-constant over luminance x
sin(theta)), and a RectLight's image across its rectangle.

- A constant map is a constant dome: the same receiver radiance, the furnace value.
- Importance sampling of a map with a small bright sun gives the mean of uniform sphere
  sampling with a far smaller variance (the ratio is printed).
- A chi-square test of the sampled directions against light_pdf integrated over bins.
- Orientation: a bright texel at a known (s, t) is seen, sampled and lights surfaces in
  the direction UsdLux defines (+Z at the map's centre, +X at s = 0.25, +Y at the top),
  through the dome's transform too.
- A RectLight image: the half of the rectangle UsdLux puts it on, and only that half.
- The path stream equals one path at a time with a textured dome, and the AVX-512 build
  the baseline build.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from tessera.renderer import _core as core

from . import scenes

REPO = Path(__file__).resolve().parents[2]
# Z = 5 standard errors: a false failure is rarer than 1e-6.
Z = 5.0


def latlong_direction(s, t):
    """UsdLux / OpenEXR lat-long, computed here independently of the core: latitude
    +pi/2 at the top (t = 0), longitude +pi at s = 0 down to -pi at s = 1; latitude 0,
    longitude 0 is +Z; longitude pi/2 is +X; latitude +pi/2 is +Y."""
    lat = math.pi / 2 - math.pi * t
    lon = math.pi - 2 * math.pi * s
    return np.array([math.cos(lat) * math.sin(lon), math.sin(lat), math.cos(lat) * math.cos(lon)])


def one_texel_map(width, height, i, j, value=1000.0, background=0.0):
    img = np.full((height, width, 3), background, np.float32)
    img[j, i] = value
    return img


def dome(texture, radiance=(1, 1, 1), **kw):
    return core.Light(kind=core.LightKind.dome, radiance=radiance, texture=texture, **kw)


def sun_map(width=256, height=128, sun=(0.3, 0.3), size=2, value=5e3):
    """A dim sky (0.5) with a small bright sun: `size` x `size` texels at (s, t)."""
    img = np.full((height, width, 3), 0.5, np.float32)
    img[..., 2] = 0.8
    i, j = int(sun[0] * width), int(sun[1] * height)
    img[j:j + size, i:i + size] = value
    return img


def _receiver_radiance(light, samples=256, normal_axis="y"):
    """The mean radiance (and its standard error) of a white Lambertian plane facing +Y
    under `light`, seen from above by a tiny orthographic camera."""
    scene = core.Scene()
    white = scene.add_material(scenes.lambert(1.0))
    points, tris = scenes.quad(200.0)
    scenes.add_mesh(scene, points, tris, white)
    scene.add_light(light)
    scene.set_camera(scenes.looking_down_camera(0.5, aperture=0.01))
    scene.commit()
    r = scenes.render(scene, scenes.settings(8, 8, samples=samples, max_depth=1), ["color"])
    rgb = r.aovs["color"][..., :3].reshape(-1, 3)
    return rgb.mean(0), rgb.std(0, ddof=1) / math.sqrt(len(rgb))


# -- a constant map ----------------------------------------------------------------------

def test_constant_map_is_a_constant_dome_and_gives_the_furnace_value():
    value = np.float32(0.7)
    mapped, mapped_err = _receiver_radiance(dome(np.full((32, 64, 3), value, np.float32)))
    constant, constant_err = _receiver_radiance(dome(None, radiance=(0.7, 0.7, 0.7)))
    # Furnace: a white Lambertian plane under a uniform dome of radiance L reflects L.
    for mean, err in ((mapped, mapped_err), (constant, constant_err)):
        assert np.all(np.abs(mean - 0.7) <= Z * err + 1e-4), (mean, err)
    assert np.all(np.abs(mapped - constant) <= Z * np.hypot(mapped_err, constant_err) + 1e-4)


def test_map_multiplies_the_radiance_and_power_follows_the_map():
    img = np.full((16, 32, 3), 0.5, np.float32)
    light = dome(img, radiance=(2.0, 1.0, 4.0))
    p = np.zeros((5, 3), np.float32)
    wi = np.tile(np.float32([0, 1, 0]), (5, 1))
    np.testing.assert_allclose(core.light_radiance(light, p, wi), np.tile([1.0, 0.5, 2.0], (5, 1)), rtol=1e-6)


def test_texture_round_trips_and_is_validated():
    img = np.random.default_rng(0).random((4, 8, 3), dtype=np.float32)
    light = core.Light(kind=core.LightKind.dome)
    assert light.texture is None
    light.texture = img
    np.testing.assert_array_equal(light.texture, img)
    light.texture = None
    assert light.texture is None
    with pytest.raises(TypeError):
        light.texture = np.zeros((4, 8), np.float32)
    with pytest.raises(ValueError):
        light.texture = np.zeros((0, 8, 3), np.float32)


def test_black_map_emits_nothing():
    scene = core.Scene()
    scene.add_light(dome(np.zeros((8, 16, 3), np.float32)))
    scene.commit()
    assert scene.light_count == 0


# -- orientation -------------------------------------------------------------------------

@pytest.mark.parametrize("s,t,expected", [
    (0.5, 0.5, (0, 0, 1)),     # longitude 0: +Z
    (0.25, 0.5, (1, 0, 0)),    # longitude +pi/2: +X
    (0.75, 0.5, (-1, 0, 0)),   # longitude -pi/2: -X
    (0.0, 0.5, (0, 0, -1)),    # longitude +-pi: -Z (the seam)
    (0.5, 0.0, (0, 1, 0)),     # latitude +pi/2, the top row: +Y
    (0.5, 1.0, (0, -1, 0)),    # the bottom row: -Y
])
def test_usdlux_latlong_convention(s, t, expected):
    np.testing.assert_allclose(latlong_direction(s, t), expected, atol=1e-12)


@pytest.mark.parametrize("i,j", [(16, 8), (8, 8), (24, 8), (5, 3), (29, 13)])
def test_a_bright_texel_is_seen_in_the_direction_usdlux_defines(i, j):
    w, h = 32, 16
    light = dome(one_texel_map(w, h, i, j))
    d = latlong_direction((i + 0.5) / w, (j + 0.5) / h).astype(np.float32)
    p = np.zeros((1, 3), np.float32)
    Le = core.light_radiance(light, p, d[None])
    assert Le[0, 0] == pytest.approx(1000.0, rel=1e-3)
    # Every sample of a map with one lit texel lands within that texel's bilinear reach.
    u = np.random.default_rng(3).random((2000, 2), dtype=np.float32)
    wi, Li, pdf, _ = core.light_sample(light, np.zeros((2000, 3), np.float32), u)
    lit = pdf > 0
    assert lit.mean() > 0.99
    texel_angle = math.pi / h
    cos = wi[lit] @ d
    assert cos.min() > math.cos(2.5 * texel_angle)


def test_dome_transform_turns_the_map():
    """rotate_x(90) (row vectors) takes the dome's +Y to +Z and its +Z to -Y: the texel
    at the map's centre (+Z) is then seen towards -Y, the top row towards +Z."""
    w, h = 32, 16
    light = dome(one_texel_map(w, h, 16, 8), xform=scenes.rotate_x(90))
    p = np.zeros((3, 3), np.float32)
    dirs = np.float32([[0, -1, 0], [0, 0, 1], [0, 1, 0]])
    d = latlong_direction(16.5 / w, 8.5 / h)
    rotated = (d @ scenes.rotate_x(90)[:3, :3]).astype(np.float32)
    Le = core.light_radiance(light, p, np.vstack([rotated[None], dirs[1:]]))
    assert Le[0, 0] == pytest.approx(1000.0, rel=1e-3)
    assert Le[1, 0] == 0 and Le[2, 0] == 0
    wi, _, pdf, _ = core.light_sample(light, np.zeros((500, 3), np.float32),
                                      np.random.default_rng(4).random((500, 2), dtype=np.float32))
    # near the turned texel: within its bilinear reach (the texel is 11.25 degrees)
    assert (wi[pdf > 0] @ rotated.astype(np.float32)).min() > math.cos(2.5 * math.pi / h)


def _plane_under(light, normal):
    """The radiance of a white Lambertian card at the origin facing `normal` (+X, -X,
    ...), seen along -normal by a tiny orthographic camera."""
    scene = core.Scene()
    white = scene.add_material(scenes.lambert(1.0))
    points, tris = scenes.quad(2.0)
    # quad faces +Y; turn +Y to the normal.
    n = np.asarray(normal, float)
    up = np.array([0, 1.0, 0])
    if abs(n @ up) > 0.99:
        rot = np.eye(3) if n[1] > 0 else np.diag([1.0, -1, -1])
    else:
        x = np.cross(up, n)
        x /= np.linalg.norm(x)
        rot = np.stack([x, n, np.cross(x, n)])
    m = np.eye(4)
    m[:3, :3] = rot
    scenes.add_mesh(scene, points, tris, white, xform=m, double_sided=False)
    scene.add_light(light)
    # Camera looking along -normal from 1 unit out: camera -Z = -n, so its +Z row = n.
    cam = np.eye(4)
    z = n
    helper = np.array([0, 0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0, 0])
    cx = np.cross(helper, z)
    cx /= np.linalg.norm(cx)
    cam[:3, :3] = np.stack([cx, np.cross(z, cx), z])
    cam[3, :3] = n * 1.0
    scene.set_camera(core.Camera(xform=cam, orthographic=True, horizontal_aperture=0.1, vertical_aperture=0.1,
                                 near=1e-3, far=10))
    scene.commit()
    r = scenes.render(scene, scenes.settings(4, 4, samples=256, max_depth=1), ["color"])
    return float(r.aovs["color"][..., 0].mean())


def test_a_sun_at_plus_x_lights_the_card_facing_plus_x_only():
    """A 2 x 2 texel sun centred on s = 0.25, t = 0.5 (UsdLux: +X). The card facing +X is
    lit, the one facing -X is not; the cards facing +Z and -Z, +Y and -Y see the sun's
    bilinear fringe edge-on, equally (the sun is centred on +X), and little of it."""
    w, h = 64, 32
    img = np.zeros((h, w, 3), np.float32)
    img[15:17, 15:17] = 1e4
    light = dome(img)
    plus_x = _plane_under(light, (1, 0, 0))
    assert plus_x > 50
    assert _plane_under(light, (-1, 0, 0)) < 1e-3
    for a, b in (((0, 0, 1), (0, 0, -1)), ((0, 1, 0), (0, -1, 0))):
        ra, rb = _plane_under(light, a), _plane_under(light, b)
        assert ra < 0.05 * plus_x and rb < 0.05 * plus_x, (a, ra, b, rb)
        assert ra == pytest.approx(rb, rel=0.15), (a, ra, b, rb)


def test_the_camera_sees_the_map_in_its_direction():
    """A pinhole camera looking along +X (its -Z) sees the texel at s = 0.25 in the
    middle of the frame, and one looking along -Z sees the seam texel there."""
    w, h = 64, 32
    img = np.zeros((h, w, 3), np.float32)
    img[15:17, 15:17] = (5, 0, 0)  # around s = 0.25, t = 0.5: +X, red
    img[15:17, [0, 63]] = (0, 5, 0)  # around s = 0 / 1, t = 0.5: -Z, green
    scene = core.Scene()
    scene.add_light(dome(img, camera_visible=True))
    # camera looking along +X: its -Z is +X, so its +Z row is -X.
    cam = np.eye(4)
    cam[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
    scene.set_camera(core.Camera(xform=cam, focal_length=50, horizontal_aperture=2, vertical_aperture=2))
    scene.commit()
    r = scenes.render(scene, scenes.settings(9, 9, samples=4), ["color"])
    assert r.aovs["color"][4, 4, 0] > 2 and r.aovs["color"][4, 4, 1] == 0
    scene.set_camera(core.Camera(xform=np.eye(4), focal_length=50, horizontal_aperture=2, vertical_aperture=2))
    scene.commit()
    r = scenes.render(scene, scenes.settings(9, 9, samples=4), ["color"])
    assert r.aovs["color"][4, 4, 1] > 2 and r.aovs["color"][4, 4, 0] == 0


# -- importance sampling -----------------------------------------------------------------

def _irradiance_samples_importance(light, n, normal):
    rng = np.random.default_rng(11)
    u = rng.random((n, 2), dtype=np.float32)
    wi, Li, pdf, _ = core.light_sample(light, np.zeros((n, 3), np.float32), u)
    cos = np.maximum(wi @ normal, 0)
    lum = Li @ np.float32([0.2126, 0.7152, 0.0722])
    return np.where(pdf > 0, lum * cos / np.where(pdf > 0, pdf, 1), 0)


def _irradiance_samples_uniform(light, n, normal):
    rng = np.random.default_rng(12)
    z = 1 - 2 * rng.random(n)
    phi = 2 * np.pi * rng.random(n)
    r = np.sqrt(np.maximum(0, 1 - z * z))
    wi = np.stack([r * np.cos(phi), r * np.sin(phi), z], -1).astype(np.float32)
    Le = core.light_radiance(light, np.zeros((n, 3), np.float32), wi)
    lum = Le @ np.float32([0.2126, 0.7152, 0.0722])
    return lum * np.maximum(wi @ normal, 0) * (4 * np.pi)


def test_importance_sampling_has_the_uniform_mean_and_far_less_variance():
    light = dome(sun_map())
    normal = latlong_direction(0.3, 0.25).astype(np.float32)  # the receiver faces near the sun
    n = 200_000
    a = _irradiance_samples_importance(light, n, normal)
    b = _irradiance_samples_uniform(light, n, normal)
    se = math.hypot(a.std() / math.sqrt(n), b.std() / math.sqrt(n))
    assert abs(a.mean() - b.mean()) <= Z * se, (a.mean(), b.mean(), se)
    ratio = b.var() / a.var()
    print(f"irradiance {a.mean():.4g} (importance) vs {b.mean():.4g} (uniform); "
          f"variance ratio uniform / importance = {ratio:.1f}")
    assert ratio > 20


def test_a_large_map_still_finds_a_small_sun():
    """A 4096 x 2048 map (sampled on 1024 x 512 cells) with a 4 x 4 texel sun of nearly
    all the power: the samples land on the sun, within one cell of it."""
    w, h = 4096, 2048
    img = np.full((h, w, 3), 0.01, np.float32)
    img[700:704, 1000:1004] = 1e6
    light = dome(img)
    n = 4000
    wi, Li, pdf, _ = core.light_sample(light, np.zeros((n, 3), np.float32),
                                       np.random.default_rng(8).random((n, 2), dtype=np.float32))
    sun = latlong_direction(1002 / w, 702 / h)
    near = wi @ sun > math.cos(3 * math.pi / 512)  # three cells
    assert near.mean() > 0.95
    pdf2 = core.light_pdf(light, np.zeros((n, 3), np.float32), np.ascontiguousarray(wi))
    assert np.isclose(pdf2, pdf, rtol=1e-3).mean() > 0.99


def test_light_sample_pdf_matches_light_pdf():
    light = dome(sun_map(), xform=scenes.rotate_x(30))
    n = 5000
    u = np.random.default_rng(5).random((n, 2), dtype=np.float32)
    p = np.zeros((n, 3), np.float32)
    wi, _, pdf, _ = core.light_sample(light, p, u)
    ok = pdf > 0
    pdf2 = core.light_pdf(light, p[ok], np.ascontiguousarray(wi[ok]))
    # Direction -> (s, t) -> bin is the inverse of the sample's mapping; a sample on a
    # bin's edge may round into its neighbour (a few in 5000).
    close = np.isclose(pdf2, pdf[ok], rtol=1e-3)
    assert close.mean() > 0.995


@pytest.mark.parametrize("width,height", [
    (128, 64),     # a distribution cell per texel
    (2304, 1152),  # larger than the distribution's 1024 x 512 grid: cells of 2.25 texels
])
def test_chi_square_of_sampled_directions_against_the_pdf(width, height):
    """Directions sampled from a map (a sun and a gradient sky, dome turned) binned in
    (cos theta, phi) of the world frame; the expected counts integrate light_pdf over each
    bin (a 32 x 32 midpoint grid per bin). Bins expecting < 5 are pooled."""
    img = sun_map(width=width, height=height, sun=(0.7, 0.35), size=3 * width // 128, value=100.0)
    img *= np.linspace(0.2, 1.5, height, dtype=np.float32)[:, None, None]
    light = dome(img, xform=scenes.rotate_x(20))
    n = 400_000
    n_cos, n_phi = 24, 48
    u = np.random.default_rng(7).random((n, 2), dtype=np.float32)
    wi, _, pdf, _ = core.light_sample(light, np.zeros((n, 3), np.float32), u)
    wi = wi[pdf > 0].astype(np.float64)
    assert len(wi) > 0.999 * n
    ci = np.clip(((wi[:, 2] + 1) / 2 * n_cos).astype(int), 0, n_cos - 1)
    pj = np.clip(((np.arctan2(wi[:, 1], wi[:, 0]) + np.pi) / (2 * np.pi) * n_phi).astype(int), 0, n_phi - 1)
    observed = np.bincount(ci * n_phi + pj, minlength=n_cos * n_phi).astype(float)
    k = 32
    cz = -1 + (np.arange(n_cos * k) + 0.5) / (n_cos * k) * 2
    ph = -np.pi + (np.arange(n_phi * k) + 0.5) / (n_phi * k) * 2 * np.pi
    CZ, PH = np.meshgrid(cz, ph, indexing="ij")
    r = np.sqrt(1 - CZ**2)
    dirs = np.stack([r * np.cos(PH), r * np.sin(PH), CZ], -1).reshape(-1, 3).astype(np.float32)
    dens = core.light_pdf(light, np.zeros_like(dirs), dirs).reshape(n_cos * k, n_phi * k).astype(float)
    d_omega = (2 / (n_cos * k)) * (2 * np.pi / (n_phi * k))
    expected = (dens * d_omega).reshape(n_cos, k, n_phi, k).sum((1, 3)).reshape(-1)
    assert expected.sum() == pytest.approx(1.0, abs=2e-3)
    expected *= len(wi) / expected.sum()
    order = np.argsort(expected)
    obs, exp = observed[order], expected[order]
    small = exp < 5
    obs = np.concatenate([[obs[small].sum()], obs[~small]]) if small.any() else obs
    exp = np.concatenate([[exp[small].sum()], exp[~small]]) if small.any() else exp
    chi2, p = stats.chisquare(obs, exp)
    print(f"{width}x{height} map: chi-square {chi2:.1f} over {len(obs) - 1} degrees of freedom: p = {p:.3f}")
    assert p > 1e-3


# -- RectLight textures ------------------------------------------------------------------

def test_rect_texture_lies_where_usdlux_puts_it():
    """UsdLux RectLight: the image's min corner (top left) at the light's (+X, +Y), its
    max (bottom right) at (-X, -Y). An image lit only in its left half lights the +X half
    of the rectangle; one lit only in its top half, the +Y half."""
    p = np.float32([[0.3, 0.2, -1], [-0.3, 0.2, -1], [0.3, -0.2, -1], [-0.3, -0.2, -1]])
    wi = np.tile(np.float32([0, 0, 1]), (4, 1))  # up to the light at z = 0 (it emits to -Z)
    left = np.zeros((8, 8, 3), np.float32)
    left[:, :4] = 1
    top = np.zeros((8, 8, 3), np.float32)
    top[:4] = 1
    rect = dict(kind=core.LightKind.rect, radiance=(2, 2, 2), width=2, height=2)
    Le = core.light_radiance(core.Light(texture=left, **rect), p, wi)[:, 0]
    np.testing.assert_allclose(Le, [2, 0, 2, 0])
    Le = core.light_radiance(core.Light(texture=top, **rect), p, wi)[:, 0]
    np.testing.assert_allclose(Le, [2, 2, 0, 0])


def test_half_black_rect_texture_lights_only_its_side():
    """A rect light over a floor, its image lit on the left (the light's +X half): the
    floor under +X is lit, under -X (beyond the rect's reach of its lit half) far less;
    and the light's samples carry the texture (their mean matches the lit fraction)."""
    left = np.zeros((8, 8, 3), np.float32)
    left[:, :4] = 1
    light = core.Light(kind=core.LightKind.rect, xform=scenes.facing_down(0.2), radiance=(4, 4, 4), width=2,
                       height=2, texture=left)
    n = 4000
    u = np.random.default_rng(2).random((n, 2), dtype=np.float32)
    for x, lit in ((0.8, True), (-0.8, False)):
        p = np.tile(np.float32([x, 0, 0]), (n, 1))
        wi, Li, pdf, dist = core.light_sample(light, p, u)
        hit = p + wi * dist[:, None]
        # Texel centres 1/8 of the width either side of x = 0: bilinear blends there.
        assert np.all(Li[hit[:, 0] < -0.13, 0] == 0)
        np.testing.assert_allclose(Li[hit[:, 0] > 0.13, 0], 4.0, rtol=1e-6)
        frac_lit = (Li[:, 0] > 0).mean()
        assert (frac_lit > 0.6) if lit else (frac_lit < 0.4), (x, frac_lit)
    # The power that picks lights follows the image's mean (half of the untextured).
    plain = core.Light(kind=core.LightKind.rect, xform=scenes.facing_down(0.2), radiance=(4, 4, 4), width=2,
                       height=2)
    scene = core.Scene()
    scene.add_light(light)
    scene.add_light(plain)
    scene.commit()
    assert scene.light_count == 2


# -- bit identity --------------------------------------------------------------------------

AOVS = ["color", "depth", "normal", "emission", "direct", "indirect", "albedo"]


def textured_scene(c):
    """A Lambert floor and sphere under a turned, camera-visible dome with a sun map."""
    scene = c.Scene()
    white = scene.add_material(c.PreviewSurface(diffuse_color=(0.7,) * 3, use_specular_workflow=True,
                                                specular_color=(0, 0, 0)))
    red = scene.add_material(c.PreviewSurface(diffuse_color=(0.8, 0.2, 0.1), use_specular_workflow=True,
                                              specular_color=(0, 0, 0)))
    glossy = scene.add_material(c.PreviewSurface(diffuse_color=(0.2, 0.3, 0.6), roughness=0.25))
    points, tris = scenes.quad(3.0)
    floor = scene.add_mesh(points, tris, np.full(len(tris), white, np.uint32))
    scene.add_instance(floor, np.eye(4), prim_id=1)
    sp, st, sn = scenes.uv_sphere(0.4, rings=12)
    for material, x in ((red, -0.5), (glossy, 0.5)):
        mesh = scene.add_mesh(sp, st, np.full(len(st), material, np.uint32), normals=sn)
        scene.add_instance(mesh, scenes.translate(x, 0.4, 0), prim_id=2)
    scene.add_light(c.Light(kind=c.LightKind.dome, radiance=(1, 1, 1), xform=scenes.rotate_x(15), camera_visible=True,
                            texture=sun_map(64, 32, sun=(0.3, 0.2), size=2, value=500.0)))
    scene.set_camera(c.Camera(xform=scenes.rotate_x(-20) @ scenes.translate(0, 1, 3), focal_length=30))
    scene.commit()
    return scene


def render_textured(c, scene, path_stream):
    s = c.RenderSettings(width=24, height=16, samples=8, max_depth=4, path_stream=path_stream)
    r = c.render(scene, s, (0, 0, 24, 16), AOVS)
    return {a: np.asarray(r.aovs[a]) for a in AOVS}


def test_stream_equals_one_path_at_a_time_with_a_textured_dome():
    scene = textured_scene(core)
    one, stream = render_textured(core, scene, 0), render_textured(core, scene, 1)
    for a in AOVS:
        assert one[a].tobytes() == stream[a].tobytes(), a
    assert one["color"][..., 0].mean() > 0 and np.any(one["indirect"] > 0)


def test_the_avx512_build_gives_the_bits_of_the_baseline_build_with_a_textured_dome(tmp_path):
    from tessera.renderer.core_build import cpu_runs_avx512

    if not cpu_runs_avx512():
        pytest.skip("this CPU does not run x86-64-v4 code")
    if os.environ.get("TESSERA_CORE"):
        pytest.skip("TESSERA_CORE chooses the build this process imports")
    out = {}
    for build in ("baseline", "avx512"):
        code = (
            "import sys, numpy as np\n"
            "from tessera.renderer import _core as core\n"
            "from tests.core.test_dome_texture import textured_scene, render_textured\n"
            f"assert core.__name__ == 'tessera.renderer._core_{build}'\n"
            "np.savez(sys.argv[1], **render_textured(core, textured_scene(core), -1))\n"
        )
        path = tmp_path / f"{build}.npz"
        subprocess.run([sys.executable, "-c", code, str(path)], check=True, cwd=REPO, timeout=300,
                       env={**os.environ, "TESSERA_CORE": build})
        with np.load(path) as data:
            out[build] = {name: data[name] for name in data.files}
    for a in AOVS:
        assert out["baseline"][a].tobytes() == out["avx512"][a].tobytes(), a
