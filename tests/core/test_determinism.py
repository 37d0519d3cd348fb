"""A pixel depends only on (pixel, sample index, frame, seed): tiles are bit-identical to
the whole frame, and results do not depend on thread count or run."""

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes

AOVS = ["color", "depth", "normal", "position", "albedo", "primId", "instanceId", "sampleCount"]


def _cornellish_scene() -> core.Scene:
    scene = core.Scene()
    white = scene.add_material(scenes.lambert(0.7))
    red = scene.add_material(core.PreviewSurface(diffuse_color=(0.7, 0.1, 0.1), roughness=0.3))
    glass = scene.add_material(core.PreviewSurface(opacity=0.0, roughness=0.2))
    points, tris = scenes.quad(2.0)
    scenes.add_mesh(scene, points, tris, white, prim_id=1)
    scenes.add_mesh(scene, points, tris, red, xform=scenes.rotate_x(90) @ scenes.translate(0, 1, -1), prim_id=2)
    sp, st, sn = scenes.uv_sphere(0.35, rings=24)
    scenes.add_mesh(scene, sp, st, glass, sn, xform=scenes.translate(0.3, 0.35, 0.2), prim_id=3)
    light = scenes.facing_down(1.9)
    scene.add_light(core.Light(kind=core.LightKind.rect, xform=light, radiance=(10, 10, 10), width=0.5, height=0.5))
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(0.1, 0.1, 0.1), camera_visible=True))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 1, 4), focal_length=30, f_stop=2.8, focus_distance=4))
    scene.commit()
    return scene


@pytest.fixture(scope="module")
def scene():
    return _cornellish_scene()


def test_tiles_are_bit_identical_to_full_frame(scene):
    s = scenes.settings(53, 37, samples=8, frame=12.0, seed=5)
    full = scenes.render(scene, s, AOVS)
    # Uneven tiles, including ones that do not align with the 16-pixel work tiles.
    xs, ys = [0, 7, 30, 53], [0, 19, 37]
    for x0, x1 in zip(xs[:-1], xs[1:]):
        for y0, y1 in zip(ys[:-1], ys[1:]):
            tile = scenes.render(scene, s, AOVS, window=(x0, y0, x1, y1))
            for aov in AOVS:
                np.testing.assert_array_equal(tile.aovs[aov], full.aovs[aov][y0:y1, x0:x1], err_msg=aov)


def test_results_do_not_depend_on_thread_count_or_run(scene):
    one = scenes.render(scene, scenes.settings(40, 30, samples=8, threads=1), AOVS)
    two = scenes.render(scene, scenes.settings(40, 30, samples=8, threads=2), AOVS)
    again = scenes.render(scene, scenes.settings(40, 30, samples=8, threads=0), AOVS)
    for aov in AOVS:
        np.testing.assert_array_equal(one.aovs[aov], two.aovs[aov])
        np.testing.assert_array_equal(one.aovs[aov], again.aovs[aov])


def test_seed_and_frame_change_the_noise_not_the_image(scene):
    a = scenes.render(scene, scenes.settings(32, 24, samples=64, seed=1), ["color"]).aovs["color"]
    b = scenes.render(scene, scenes.settings(32, 24, samples=64, seed=2), ["color"]).aovs["color"]
    c = scenes.render(scene, scenes.settings(32, 24, samples=64, seed=1, frame=2.0), ["color"]).aovs["color"]
    assert not np.array_equal(a, b) and not np.array_equal(a, c)
    # Same expectation: each pixel's difference between two runs has mean zero, and the
    # pixels' differences are independent, so their spread gives the standard error of
    # the mean difference. Z = 5: a false failure is rarer than 1e-6.
    for other in (b, c):
        diff = (a[..., :3] - other[..., :3]).astype(np.float64).ravel()
        stderr = diff.std(ddof=1) / np.sqrt(diff.size)
        assert abs(diff.mean()) < 5 * stderr, (diff.mean(), stderr)


def test_progress_reports_and_cancels(scene):
    calls = []

    def progress(done, total):
        calls.append((done, total))
        return True

    scenes.render(scene, scenes.settings(32, 32, samples=2), ["color"], progress=progress)
    assert calls[-1] == (32 * 32, 32 * 32)
    with pytest.raises(core.Cancelled):
        scenes.render(scene, scenes.settings(64, 64, samples=64), ["color"], progress=lambda d, t: False)


def test_aov_values_are_consistent(scene):
    r = scenes.render(scene, scenes.settings(40, 30, samples=4), AOVS)
    depth, alpha = r.aovs["depth"][..., 0], r.aovs["color"][..., 3]
    hit = np.isfinite(depth)
    assert hit.any() and (~hit).any()
    assert np.all(alpha[~hit] == 0)
    normals = r.aovs["normal"][hit]
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-4)
    assert set(np.unique(r.aovs["primId"][hit])) <= {1.0, 2.0, 3.0}
    assert np.all(r.aovs["sampleCount"] == 4)
    # depth is the distance along the view axis (-Z) of the world position.
    cam_z = 4.0
    np.testing.assert_allclose(cam_z - r.aovs["position"][hit][:, 2], depth[hit], rtol=1e-4, atol=1e-4)


def test_unknown_aov_and_bad_window_are_value_errors(scene):
    with pytest.raises(ValueError, match="unknown AOV"):
        scenes.render(scene, scenes.settings(8, 8), ["beauty"])
    with pytest.raises(ValueError, match="window"):
        scenes.render(scene, scenes.settings(8, 8), ["color"], window=(0, 0, 9, 8))


def test_non_finite_samples_never_reach_the_film_and_are_counted():
    scene = core.Scene()
    bad = scene.add_material(core.PreviewSurface(diffuse_color=(0.5, 0.5, 0.5), emissive_color=(float("inf"), 0, 0)))
    good = scene.add_material(scenes.lambert(0.5))
    points, tris = scenes.quad(1.0)
    scenes.add_mesh(scene, points, tris, bad, xform=scenes.translate(-0.6, 0, 0))
    scenes.add_mesh(scene, points, tris, good, xform=scenes.translate(0.6, 0, 0))
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(1, 1, 1), camera_visible=True))
    scene.set_camera(scenes.looking_down_camera(3.0, aperture=30.0, orthographic=True))
    scene.commit()
    r = scenes.render(scene, scenes.settings(24, 12, samples=4), AOVS)
    assert r.nan_count > 0
    for aov in ("color", "normal", "position", "albedo"):
        assert np.all(np.isfinite(r.aovs[aov])), aov
    # Pixels that saw only the good quad and the dome are untouched by the bad samples.
    assert r.aovs["color"][..., :3].max() < 10
