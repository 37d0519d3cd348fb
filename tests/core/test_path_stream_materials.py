"""The path stream's glossy lanes (materials/opaque_base.h: UsdPreviewSurface's GGX lobe
over its diffuse one, in both workflows, metals included) give the bits of one path at a
time on every AOV, under each kind of UsdLux light (domes constant and textured among
them, and all the infinite kinds at once), with vertex colours, on flat meshes
and on smooth-normal ones, beside Lambert lanes and the materials that stay lane by lane
(clearcoat, glass, mirrors). The baseline build runs this file too (TESSERA_CORE=baseline),
so the baseline build's lanes are checked against its one path at a time as well."""

import os
import subprocess
import sys

import numpy as np
import pytest

from tessera.renderer import _core as core
from tessera.renderer.core_build import cpu_runs_avx512

from . import scenes
from .test_path_stream import REPO, _assert_same_bits, _render


def _rotate_z(degrees: float) -> np.ndarray:
    """USD row-vector rotation about Z."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, s, 0, 0], [-s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=np.float64)


def _sky(width: int = 64, height: int = 32, sun=(0.3, 0.3)) -> np.ndarray:
    """An HDR lat-long map: a sky from blue at the top to a warm horizon, a dark ground, a
    small bright sun at (s, t) = sun (the importance-sampled part)."""
    t = (np.arange(height, dtype=np.float32) + 0.5) / height
    img = np.empty((height, width, 3), np.float32)
    img[...] = np.where(t[:, None, None] < 0.5, [0.3, 0.45, 0.8], [0.08, 0.07, 0.05])
    img *= (1.2 - np.abs(t - 0.5))[:, None, None]
    img[:, : width // 4, 0] += 0.2  # not symmetric in longitude
    i, j = int(sun[0] * width), int(sun[1] * height)
    img[j:j + 2, i:i + 2] = (400, 380, 300)
    return img


LIGHTS = {
    "quad": None,  # the emissive quad alone
    "rect": dict(kind=core.LightKind.rect, xform=scenes.facing_down(1.6, x=0.3), radiance=(4, 4, 4),
                 width=0.4, height=0.3),
    "sphere": dict(kind=core.LightKind.sphere, xform=scenes.translate(-0.3, 1.5, 0.2), radiance=(6, 5, 4),
                   radius=0.12),
    "disk": dict(kind=core.LightKind.disk, xform=scenes.facing_down(1.7, z=-0.2), radiance=(5, 5, 5),
                 radius=0.15),
    "distant": dict(kind=core.LightKind.distant, xform=scenes.rotate_x(-60), radiance=(2, 2, 2), angle=3.0),
    "cylinder": dict(kind=core.LightKind.cylinder, xform=scenes.translate(0, 1.7, 0), radiance=(3, 3, 3),
                     radius=0.05, length=0.6),
    "line": dict(kind=core.LightKind.cylinder, xform=scenes.translate(0.1, 1.6, 0.1), radiance=(2, 2, 2),
                 radius=0.03, length=0.5, treat_as_point=True),
    "dome": dict(kind=core.LightKind.dome, radiance=(0.3, 0.35, 0.4), camera_visible=True),
    "textured_dome": dict(kind=core.LightKind.dome, radiance=(0.8, 0.8, 0.8), texture=_sky(),
                          xform=_rotate_z(20) @ scenes.rotate_x(-15), camera_visible=True),
    # Delta lights, which BSDF sampling cannot hit.
    "point": dict(kind=core.LightKind.sphere, xform=scenes.translate(0.2, 1.6, 0.3), radiance=(2, 2, 2),
                  radius=0.1, treat_as_point=True),
    "delta_distant": dict(kind=core.LightKind.distant, xform=scenes.rotate_x(-50), radiance=(1.5, 1.5, 1.5),
                          angle=0.0),
    # A camera-visible rect, a small far one (sampled by area) and a sphere together.
    "several": [dict(kind=core.LightKind.rect, xform=scenes.facing_down(1.95, z=0.3), radiance=(3, 3, 3),
                     width=0.5, height=0.4, camera_visible=True),
                dict(kind=core.LightKind.rect, xform=scenes.facing_down(1.9, x=-0.8), radiance=(40, 40, 40),
                     width=0.05, height=0.04),
                dict(kind=core.LightKind.sphere, xform=scenes.translate(0.6, 1.2, -0.3), radiance=(4, 3, 2),
                     radius=0.08, camera_visible=True)],
    # Every infinite kind at once (two domes with their own maps, a sun's cone, a delta
    # distant light) beside a rect, a disk and a cylinder: misses add each infinite light
    # in turn.
    "mix": [dict(kind=core.LightKind.dome, radiance=(0.5, 0.5, 0.5), texture=_sky(sun=(0.7, 0.2)),
                 camera_visible=True),
            dict(kind=core.LightKind.dome, radiance=(0.3, 0.3, 0.3), texture=_sky(32, 16, sun=(0.1, 0.4)),
                 xform=scenes.rotate_x(30)),
            dict(kind=core.LightKind.dome, radiance=(0.05, 0.06, 0.08)),
            dict(kind=core.LightKind.distant, xform=scenes.rotate_x(-60), radiance=(2, 2, 2), angle=3.0),
            dict(kind=core.LightKind.distant, xform=scenes.rotate_x(-50), radiance=(1, 1, 1), angle=0.0),
            dict(kind=core.LightKind.rect, xform=scenes.facing_down(1.6, x=0.3), radiance=(4, 4, 4),
                 width=0.4, height=0.3),
            dict(kind=core.LightKind.disk, xform=scenes.facing_down(1.7, z=-0.2), radiance=(5, 5, 5),
                 radius=0.15),
            dict(kind=core.LightKind.cylinder, xform=scenes.translate(0, 1.7, 0), radiance=(3, 3, 3),
                 radius=0.05, length=0.6)],
}


def light_and_look(scene, light: str, emitter: int, lamp_prim_id: int) -> None:
    """LIGHTS[light] (None: an emissive quad of material `emitter` under the ceiling), the
    camera looking into the box, and commit."""
    c = core
    if LIGHTS[light] is None:
        lp, lt = scenes.quad(0.5)
        lamp = scene.add_mesh(lp, lt[:, ::-1].copy(), np.full(2, emitter, np.uint32))
        scene.add_instance(lamp, scenes.translate(0, 1.9, 0), prim_id=lamp_prim_id, double_sided=False)
    else:
        for kw in LIGHTS[light] if isinstance(LIGHTS[light], list) else [LIGHTS[light]]:
            scene.add_light(c.Light(**kw))
    scene.set_camera(c.Camera(xform=scenes.translate(0, 1, 3.5), focal_length=28))
    scene.commit()


def _glossy_scene(light: str):
    """An open box (a distant light and a dome reach in) of glossy walls: the default
    material, a specular-workflow wall, a rough metal floor, vertex-coloured metallic
    workflow, Lambert beside them, and spheres of gold, clearcoat and glass."""
    c = core
    scene = c.Scene()
    default = scene.add_material(c.PreviewSurface(diffuse_color=(0.7, 0.6, 0.5)))
    specular = scene.add_material(c.PreviewSurface(diffuse_color=(0.2, 0.4, 0.6), use_specular_workflow=True,
                                                   specular_color=(0.3, 0.2, 0.1), roughness=0.4))
    metal = scene.add_material(c.PreviewSurface(diffuse_color=(0.9, 0.6, 0.3), metallic=1.0, roughness=0.25))
    tinted = scene.add_material(c.PreviewSurface(use_vertex_color=True, metallic=0.5, roughness=0.6, ior=1.8))
    white = scene.add_material(scenes.lambert(0.7))
    gold = scene.add_material(c.PreviewSurface(diffuse_color=(1.0, 0.77, 0.34), metallic=1.0, roughness=0.1))
    coat = scene.add_material(c.PreviewSurface(diffuse_color=(0.5, 0.1, 0.1), clearcoat=1.0, roughness=0.5))
    glass = scene.add_material(c.PreviewSurface(opacity=0.0, roughness=0.1))
    emitter = scene.add_material(c.PreviewSurface(diffuse_color=(0, 0, 0), use_specular_workflow=True,
                                                  specular_color=(0, 0, 0), emissive_color=(10, 9, 8)))
    points, tris = scenes.quad(2.0)
    floor = scene.add_mesh(points, tris, np.full(2, metal, np.uint32))
    scene.add_instance(floor, np.eye(4), prim_id=1)
    colors = np.array([[[1, 0, 0], [0, 1, 0], [0, 0, 1]]] * 2, np.float32)
    back = scene.add_mesh(points, tris, np.full(2, tinted, np.uint32), colors=colors)
    scene.add_instance(back, scenes.rotate_x(90) @ scenes.translate(0, 1, -1), prim_id=2)
    side = scene.add_mesh(points, tris, np.array([default, specular], np.uint32))
    scene.add_instance(side, _rotate_z(-90) @ scenes.translate(-1, 1, 0), prim_id=3)  # facing +X
    scene.add_instance(side, _rotate_z(90) @ scenes.translate(1, 1, 0), prim_id=4)  # facing -X
    sp, st, sn = scenes.uv_sphere(0.25, rings=16)
    for material, x, z in ((gold, -0.5, 0.1), (coat, 0.0, 0.3), (glass, 0.5, 0.1), (white, 0.0, -0.5),
                           (default, 0.5, -0.5)):
        mesh = scene.add_mesh(sp, st, np.full(len(st), material, np.uint32), normals=sn)
        scene.add_instance(mesh, scenes.translate(x, 0.25, z), prim_id=5)
    light_and_look(scene, light, emitter, lamp_prim_id=6)
    return scene


@pytest.mark.parametrize("light", list(LIGHTS))
def test_glossy_lanes_give_the_bits_of_one_path_at_a_time(light):
    scene = _glossy_scene(light)
    one = _render(core, scene, 0)
    assert np.any(one["direct"] > 0) and np.any(one["indirect"] > 0)
    _assert_same_bits(one, _render(core, scene, 1))


@pytest.mark.parametrize("kw", [{"max_depth": 1}, {"clamp_indirect": 0.3, "seed": 3}, {"roulette_depth": 1}])
def test_glossy_lanes_keep_the_bits_under_other_settings(kw):
    scene = _glossy_scene("rect")
    _assert_same_bits(_render(core, scene, 0, **kw), _render(core, scene, 1, **kw))


@pytest.mark.parametrize("light", ["textured_dome", "mix"])
def test_under_domes_a_tile_and_a_thread_count_keep_the_bits_of_one_path_at_a_time(light):
    """Misses under textured domes end in the lanes: a tile of the stream is that window
    of one path at a time's frame, and two threads give one thread's bits."""
    scene = _glossy_scene(light)
    frame = _render(core, scene, 0)
    assert np.any(frame["emission"] > 0)  # camera rays see the dome
    tile = _render(core, scene, 1, window=(13, 5, 31, 22))
    for name in frame:
        channels = frame[name].size // (30 * 40)
        full = frame[name].reshape(30, 40, channels)[5:22, 13:31]
        assert full.tobytes() == tile[name].reshape(17, 18, channels).tobytes(), name
    _assert_same_bits(_render(core, scene, 1, threads=1), _render(core, scene, 1, threads=2))


def test_glossy_lanes_keep_the_bits_without_data_aovs():
    scene = _glossy_scene("sphere")
    beauty = []
    for path_stream in (0, 1):
        s = core.RenderSettings(width=40, height=30, samples=12, path_stream=path_stream)
        beauty.append(np.asarray(core.render(scene, s, (0, 0, 40, 30), ["color"]).aovs["color"]))
    assert beauty[0].tobytes() == beauty[1].tobytes()


@pytest.mark.parametrize("light", ["sphere", "rect", "disk", "distant", "point", "delta_distant", "several", "cylinder",
                                   "line", "dome", "textured_dome", "mix"])
def test_the_avx512_build_gives_the_bits_of_the_baseline_build_on_glossy_lanes(tmp_path, light):
    """Under each light the lanes sample (integrator/lane_lights.h), hits of the area
    lights by BSDF-sampled rays, and rays that leave the scene under domes and a distant
    cone, which the lanes weigh too."""
    if not cpu_runs_avx512():
        pytest.skip("this CPU does not run x86-64-v4 code")
    if os.environ.get("TESSERA_CORE"):
        pytest.skip("TESSERA_CORE chooses the build this process imports")
    images = {}
    for build in ("baseline", "avx512"):
        code = (
            "import sys, numpy as np\n"
            "from tessera.renderer import _core as core\n"
            "from tests.core.test_path_stream_materials import _glossy_scene\n"
            "from tests.core.test_path_stream import _render\n"
            f"assert core.__name__ == 'tessera.renderer._core_{build}'\n"
            f"np.savez(sys.argv[1], **_render(core, _glossy_scene({light!r}), -1))\n"
        )
        out = tmp_path / f"{build}.npz"
        env = {**os.environ, "TESSERA_CORE": build}
        subprocess.run([sys.executable, "-c", code, str(out)], check=True, env=env, cwd=REPO, timeout=300)
        with np.load(out) as data:
            images[build] = {name: data[name] for name in data.files}
    _assert_same_bits(images["baseline"], images["avx512"])
