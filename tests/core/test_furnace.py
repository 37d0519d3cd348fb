"""Furnace tests: analytic answers for whole renders."""

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes


def _assert_mean(values: np.ndarray, expected: float, sigmas: float = 5.0) -> None:
    """Mean of independent pixel estimates against `expected`, tolerance from their spread."""
    values = values.reshape(-1)
    mean = float(values.mean())
    stderr = float(values.std(ddof=1) / np.sqrt(values.size))
    assert abs(mean - expected) <= sigmas * stderr + 1e-4 * expected, (mean, expected, stderr)


def test_white_furnace_convex_lambert_sphere_returns_dome_radiance():
    scene = core.Scene()
    white = scene.add_material(scenes.lambert(1.0))
    points, tris, normals = scenes.uv_sphere(1.0)
    scenes.add_mesh(scene, points, tris, white, normals)
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(0.5, 0.5, 0.5), camera_visible=True))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 0, 4), focal_length=50))
    scene.commit()
    r = scenes.render(scene, scenes.settings(48, 48, samples=16, max_depth=16), ["color"])
    color = r.aovs["color"]
    hit = color[..., 3] == 1.0
    assert hit.sum() > 200
    _assert_mean(color[hit][:, :3], 0.5)
    # Background pixels see the dome itself, exactly.
    assert np.all(np.abs(color[color[..., 3] == 0][:, :3] - 0.5) < 1e-6)


def test_white_furnace_with_interreflections_returns_dome_radiance():
    """Albedo 1 everywhere: radiance equals the dome's wherever light bounces many times."""
    scene = core.Scene()
    white = scene.add_material(scenes.lambert(1.0))
    points, tris = scenes.quad(2.0)
    # An open box (floor and three walls) and a sphere inside it: plenty of concavity.
    for xform in [np.eye(4), scenes.rotate_x(90) @ scenes.translate(0, 1, -1),
                  np.array([[0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 1, 0], [-1, 1, 0, 1]], float),
                  np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [1, 1, 0, 1]], float)]:
        scenes.add_mesh(scene, points, tris, white, xform=xform)
    sp, st, sn = scenes.uv_sphere(0.4, rings=32)
    scenes.add_mesh(scene, sp, st, white, sn, xform=scenes.translate(0, 0.4, 0))
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(1, 1, 1), camera_visible=True))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 1, 4.5), focal_length=35))
    scene.commit()
    r = scenes.render(scene, scenes.settings(40, 40, samples=32, max_depth=200), ["color"])
    color = r.aovs["color"][..., :3]
    _assert_mean(color, 1.0)
    assert r.nan_count == 0


@pytest.mark.parametrize("albedo, roulette_depth", [(0.0, 3), (0.5, 3), (0.8, 3), (0.8, 1), (0.8, 12)])
def test_inside_emissive_diffuse_sphere_radiance_is_emission_over_one_minus_albedo(albedo, roulette_depth):
    """Closed sphere, uniform emission Le and albedo rho: L = Le / (1 - rho) everywhere.

    Exercises emissive-triangle lights, NEE from inside a light and MIS with mesh emitters;
    Russian roulette from the first bounce or not before the twelfth leaves it unbiased.
    """
    scene = core.Scene()
    mat = core.PreviewSurface(diffuse_color=(albedo,) * 3, use_specular_workflow=True,
                              specular_color=(0, 0, 0), emissive_color=(0.25, 0.25, 0.25))
    m = scene.add_material(mat)
    points, tris, normals = scenes.uv_sphere(1.0, rings=24)
    scenes.add_mesh(scene, points, tris, m, normals, double_sided=True)
    scene.set_camera(core.Camera(xform=scenes.translate(0, 0, 0.3), focal_length=20))
    scene.commit()
    r = scenes.render(scene, scenes.settings(32, 32, samples=16, max_depth=64, roulette_depth=roulette_depth),
                      ["color"])
    _assert_mean(r.aovs["color"][..., :3], 0.25 / (1 - albedo))


def test_indirect_clamp_bounds_indirect_light_and_leaves_direct_light_alone():
    """A small bright light over a white box: indirect fireflies are capped, direct light
    (one scattering event) is not touched, and clamp 0 changes nothing."""
    scene = core.Scene()
    white = scene.add_material(scenes.lambert(0.8))
    points, tris = scenes.quad(2.0)
    scenes.add_mesh(scene, points, tris, white)
    scenes.add_mesh(scene, points, tris, white, xform=scenes.rotate_x(90) @ scenes.translate(0, 1, -1))
    scene.add_light(core.Light(kind=core.LightKind.sphere, xform=scenes.translate(0, 1.5, 0), radiance=(400, 400, 400),
                               radius=0.05))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 1, 4), focal_length=35))
    scene.commit()
    aovs = ["color", "direct", "indirect"]
    base = scenes.render(scene, scenes.settings(24, 24, samples=16, max_depth=6), aovs)
    off = scenes.render(scene, scenes.settings(24, 24, samples=16, max_depth=6, clamp_indirect=0.0), aovs)
    clamped = scenes.render(scene, scenes.settings(24, 24, samples=16, max_depth=6, clamp_indirect=0.05), aovs)
    np.testing.assert_array_equal(base.aovs["color"], off.aovs["color"])
    np.testing.assert_array_equal(base.aovs["direct"], clamped.aovs["direct"])
    # Each indirect contribution (at most two per bounce: NEE and an emitter hit) is capped.
    assert clamped.aovs["indirect"].max() <= 0.05 * 2 * (6 - 1) + 1e-6
    assert clamped.aovs["indirect"].max() < 0.5 * base.aovs["indirect"].max()
    assert clamped.aovs["indirect"].mean() < base.aovs["indirect"].mean()
