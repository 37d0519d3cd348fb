"""The path stream (integrator/path_stream.cpp: 16 paths a vertex at a time, Lambert
vertices and far emissive triangles computed across the lanes) gives the same bits as one
path at a time (trace_path), on every AOV; and the AVX-512 build of the core gives the
same bits as the baseline x86-64 build. A farm mixing machines relies on both."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tessera.renderer import _core as core
from tessera.renderer.core_build import cpu_runs_avx512

from . import scenes

REPO = Path(__file__).resolve().parents[2]
AOVS = ["color", "depth", "normal", "position", "albedo", "primId", "instanceId", "sampleCount",
        "emission", "direct", "indirect"]


def _box_scene(core_module, emitter_albedo: float = 0.0, dome: bool = True):
    """Lambert walls, one with vertex colours, a rotated (non-identity) instance, a
    glossy sphere and a glass one (lane by lane), an emissive quad near the ceiling
    (solid-angle sampling near it, area sampling far), a rect light and a dome."""
    c = core_module
    scene = c.Scene()
    white = scene.add_material(c.PreviewSurface(diffuse_color=(0.7, 0.7, 0.7), use_specular_workflow=True,
                                                specular_color=(0, 0, 0)))
    tinted = scene.add_material(c.PreviewSurface(use_specular_workflow=True, specular_color=(0, 0, 0),
                                                 use_vertex_color=True))
    glossy = scene.add_material(c.PreviewSurface(diffuse_color=(0.6, 0.2, 0.1), roughness=0.3, metallic=0.2))
    glass = scene.add_material(c.PreviewSurface(opacity=0.0, roughness=0.1))
    emitter = scene.add_material(c.PreviewSurface(diffuse_color=(emitter_albedo,) * 3, use_specular_workflow=True,
                                                  specular_color=(0, 0, 0), emissive_color=(12, 10, 8)))
    points, tris = scenes.quad(2.0)
    floor = scene.add_mesh(points, tris, np.full(2, white, np.uint32))
    scene.add_instance(floor, np.eye(4), prim_id=1)
    colors = np.array([[[1, 0, 0], [0, 1, 0], [0, 0, 1]]] * 2, np.float32)
    back = scene.add_mesh(points, tris, np.full(2, tinted, np.uint32), colors=colors)
    scene.add_instance(back, scenes.rotate_x(90) @ scenes.translate(0, 1, -1), prim_id=2)
    scene.add_instance(floor, scenes.rotate_x(180) @ scenes.translate(0, 2, 0), prim_id=3, double_sided=False)
    sp, st, sn = scenes.uv_sphere(0.3, rings=16)
    for material, x in ((glossy, -0.4), (glass, 0.4), (white, 0.0)):
        mesh = scene.add_mesh(sp, st, np.full(len(st), material, np.uint32), normals=sn)
        scene.add_instance(mesh, scenes.translate(x, 0.3, 0.1 if material != white else -0.5), prim_id=4)
    lp, lt = scenes.quad(0.5)
    lamp = scene.add_mesh(lp, lt[:, ::-1].copy(), np.full(2, emitter, np.uint32))
    scene.add_instance(lamp, scenes.translate(0, 1.98, 0), prim_id=5, double_sided=False)
    scene.add_light(c.Light(kind=c.LightKind.rect, xform=scenes.facing_down(1.5, x=0.7), radiance=(3, 3, 3),
                            width=0.2, height=0.2))
    if dome:
        scene.add_light(c.Light(kind=c.LightKind.dome, radiance=(0.05, 0.06, 0.08), camera_visible=True))
    scene.set_camera(c.Camera(xform=scenes.translate(0, 1, 3.5), focal_length=28))
    scene.commit()
    return scene


def _render(core_module, scene, path_stream: int, window=None, **kw):
    kw.setdefault("samples", 12)
    s = core_module.RenderSettings(width=40, height=30, path_stream=path_stream, **kw)
    result = core_module.render(scene, s, window or (0, 0, s.width, s.height), AOVS)
    return {name: np.asarray(result.aovs[name]) for name in AOVS}


def _assert_same_bits(a: dict, b: dict) -> None:
    for name in AOVS:
        assert a[name].tobytes() == b[name].tobytes(), f"AOV {name} differs"


@pytest.fixture(scope="module")
def scene():
    return _box_scene(core)


@pytest.mark.parametrize("kw", [
    {},
    {"max_depth": 2, "roulette_depth": 1},
    {"max_depth": 0},
    {"clamp_indirect": 0.5, "seed": 7, "frame": 3.0},
    {"filter": "box", "filter_width": 1.0, "samples": 33},
])
def test_the_stream_gives_the_bits_of_one_path_at_a_time(scene, kw):
    one, stream = _render(core, scene, 0, **kw), _render(core, scene, 1, **kw)
    if kw.get("max_depth", 1) > 0:
        assert np.any(one["indirect"] > 0) and np.any(one["direct"] > 0)
    _assert_same_bits(one, stream)


@pytest.mark.parametrize("camera", [
    # A pinhole (camera rays made across the lanes) off the axes, shifted film, near clip.
    {"xform": scenes.rotate_x(-8) @ scenes.translate(0.2, 1.1, 3.4), "focal_length": 24,
     "horizontal_aperture_offset": 1.5, "vertical_aperture_offset": -0.8, "near": 1.2},
    {"focal_length": 28, "f_stop": 2.0, "focus_distance": 3.0},  # depth of field: lane by lane
    {"orthographic": True, "horizontal_aperture": 30.0, "vertical_aperture": 22.5},
])
def test_camera_rays_of_the_stream_are_those_of_one_path_at_a_time(camera):
    scene = _box_scene(core)
    camera.setdefault("xform", scenes.translate(0, 1, 3.5))
    scene.set_camera(core.Camera(**camera))
    scene.commit()
    one, stream = _render(core, scene, 0), _render(core, scene, 1)
    assert np.any(one["depth"] < np.inf) and np.any(one["indirect"] > 0)
    _assert_same_bits(one, stream)


def test_a_tile_of_the_stream_is_the_frame_of_one_path_at_a_time(scene):
    frame = _render(core, scene, 0)
    tile = _render(core, scene, 1, window=(13, 5, 31, 22))
    for name in AOVS:
        channels = frame[name].size // (30 * 40)
        full = frame[name].reshape(30, 40, channels)[5:22, 13:31]
        assert full.tobytes() == tile[name].reshape(17, 18, channels).tobytes(), name


def test_the_stream_does_not_depend_on_the_thread_count(scene):
    _assert_same_bits(_render(core, scene, 1, threads=1), _render(core, scene, 1, threads=2))


def test_without_infinite_lights_a_miss_ends_the_path_with_the_same_bits():
    scene = _box_scene(core, dome=False)
    one = _render(core, scene, 0)
    assert np.any(one["depth"] == np.inf)  # some camera rays leave the box
    _assert_same_bits(one, _render(core, scene, 1))


def test_a_reflective_emitter_takes_the_scalar_path_with_the_same_bits():
    scene = _box_scene(core, emitter_albedo=0.5)
    _assert_same_bits(_render(core, scene, 0), _render(core, scene, 1))


@pytest.mark.parametrize("path_stream", [0, 1])
def test_asking_for_fewer_aovs_leaves_the_beauty_bits_alone(scene, path_stream):
    """Without a data AOV (depth, normal, ...) a first hit records coverage alone."""
    s = core.RenderSettings(width=40, height=30, samples=12, path_stream=path_stream)
    beauty = core.render(scene, s, (0, 0, 40, 30), ["color", "alpha", "sampleCount"])
    full = _render(core, scene, path_stream)
    assert np.asarray(beauty.aovs["color"]).tobytes() == full["color"].tobytes()
    assert np.any(np.asarray(beauty.aovs["alpha"]) == 0) and np.any(np.asarray(beauty.aovs["alpha"]) == 1)


def _render_with_build(build: str, out: Path) -> dict:
    """The box scene rendered by `build` at its default (one path at a time on baseline,
    the 16-wide stream on AVX-512), in a process of its own as a farm worker would."""
    code = (
        "import sys, numpy as np\n"
        "from tessera.renderer import _core as core\n"
        "from tests.core.test_path_stream import _box_scene, _render\n"
        f"assert core.__name__ == 'tessera.renderer._core_{build}'\n"
        "np.savez(sys.argv[1], wide=core.wide_lanes, **_render(core, _box_scene(core), -1))\n"
    )
    env = {**os.environ, "TESSERA_CORE": build}
    subprocess.run([sys.executable, "-c", code, str(out)], check=True, env=env, cwd=REPO, timeout=300)
    with np.load(out) as data:
        return {name: data[name] for name in data.files}


def test_the_avx512_build_gives_the_bits_of_the_baseline_build(tmp_path):
    if not cpu_runs_avx512():
        pytest.skip("this CPU does not run x86-64-v4 code")
    if os.environ.get("TESSERA_CORE"):
        pytest.skip("TESSERA_CORE chooses the build this process imports")
    assert core.__name__ == "tessera.renderer._core_avx512"  # the package imports the build its CPU runs
    baseline = _render_with_build("baseline", tmp_path / "baseline.npz")
    wide = _render_with_build("avx512", tmp_path / "avx512.npz")
    assert wide.pop("wide") and not baseline.pop("wide")
    _assert_same_bits(baseline, wide)
