"""The path stream's lanes with shading programs (integrator/lane_materials.h): textured
base colour, roughness and metallic, normal maps (the tangent frame from the uvs, mirrored
shells included), a constant `normal`, cut-out cards and vertex colours give the bits of one
path at a time on every AOV, under the lights the lanes sample and those they do not; lanes
whose texel leaves the lanes' BSDF (roughness 0: a mirror) take advance_path() beside the
others; a textured coat and a transmissive textured opacity stay lane by lane. The
baseline build runs this file too (TESSERA_CORE=baseline), and the AVX-512 build gives the
baseline build's bits."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tessera.renderer import _core as core
from tessera.renderer.core_build import cpu_runs_avx512

from . import scenes
from . import textures as tx
from .test_path_stream import REPO, _assert_same_bits, _render
from .test_path_stream_materials import _rotate_z, light_and_look


def _write_textures(folder: Path) -> dict[str, Path]:
    """Small float maps (resident): a colour map with alpha holes, roughness with texels of
    0 (mirror texels, outside the lanes' BSDF), metallic, and a tangent-space normal map of
    strong random tilts."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(15)
    colour = rng.random((32, 32, 4), dtype=np.float32)
    colour[..., 3] = (np.indices((32, 32)).sum(0) // 4 % 2).astype(np.float32) * 0.8 + 0.1  # cut-out stripes
    rough = rng.random((32, 32, 1), dtype=np.float32) * 0.8 + 0.1
    rough[rng.random((32, 32)) < 0.25] = 0.0
    metal = (rng.random((16, 16, 1)) < 0.5).astype(np.float32)
    tilt = rng.normal(0, 0.6, (16, 16, 2)).astype(np.float32)
    n = np.concatenate([tilt, np.ones((16, 16, 1), np.float32)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return {
        "colour": tx.write_texture(folder / "colour.tx", colour),
        "rough": tx.write_texture(folder / "rough.tx", rough),
        "metal": tx.write_texture(folder / "metal.tx", metal),
        "normal": tx.write_texture(folder / "normal.tx", (n + 1) / 2),
    }


def _program(files: dict[str, Path], colour=False, rough=False, metal=False, normal=False, cutout=False,
             coat=False, opacity=False) -> core.ShadingProgram:
    """st -> the chosen maps -> their inputs (the normal map with the spec's scale 2, bias -1)."""
    prog = core.ShadingProgram()
    prog.primvar(0, "st", (0, 0, 0, 0))
    reg = 1
    for use, key, name, component, scale, bias in (
            (colour, "colour", "diffuseColor", 0, (1, 1, 1, 1), (0, 0, 0, 0)),
            (rough, "rough", "roughness", 0, (1, 1, 1, 1), (0, 0, 0, 0)),
            (metal, "metal", "metallic", 0, (1, 1, 1, 1), (0, 0, 0, 0)),
            (normal, "normal", "normal", 0, (2, 2, 2, 1), (-1, -1, -1, 0)),
            (cutout or opacity, "colour", "opacity", 3, (1, 1, 1, 1), (0, 0, 0, 0)),
            (coat, "rough", "clearcoat", 0, (1, 1, 1, 1), (0, 0, 0, 0))):
        if not use:
            continue
        tex = prog.add_texture(str(files[key]), "repeat", "repeat")
        prog.texture(reg, 0, tex, scale, bias, (0.5, 0.5, 1, 1))
        prog.bind(name, reg, component)
        reg += 1
    return prog


def _sphere_uvs(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Per-corner (longitude, latitude) uvs, two turns around, so the shells meet mirrored."""
    p = points[tris]
    u = (np.arctan2(p[..., 2], p[..., 0]) / np.pi + 1) % 2
    v = np.arccos(np.clip(p[..., 1] / np.linalg.norm(p, axis=-1), -1, 1)) / np.pi
    return np.stack([u, v], -1).astype(np.float32)


def _textured_scene(light: str, folder: Path):
    """An open box of textured walls: a colour-mapped default floor, a rough map with mirror
    texels, normal-mapped glossy and Lambert walls (one mirrored shell), a constant tilted
    normal, a cut-out card, vertex colours with a roughness map, metallic-mapped spheres,
    and a textured coat and a transmissive opacity map (both lane by lane)."""
    c = core
    f = _write_textures(folder)
    scene = c.Scene()
    floor_m = scene.add_material(c.PreviewSurface(diffuse_color=(0.7, 0.6, 0.5)), _program(f, colour=True))
    rough_m = scene.add_material(c.PreviewSurface(diffuse_color=(0.3, 0.5, 0.6)), _program(f, rough=True))
    bumpy = scene.add_material(c.PreviewSurface(diffuse_color=(0.6, 0.6, 0.6), roughness=0.35),
                               _program(f, normal=True))
    bumpy_lambert = scene.add_material(scenes.lambert(0.6), _program(f, colour=True, normal=True))
    tilted = scene.add_material(c.PreviewSurface(diffuse_color=(0.5, 0.7, 0.4), roughness=0.4,
                                                 normal=(0.3, -0.2, 0.93)))
    card = scene.add_material(c.PreviewSurface(roughness=0.6, opacity_threshold=0.5),
                              _program(f, colour=True, cutout=True))
    tinted = scene.add_material(c.PreviewSurface(use_vertex_color=True, roughness=0.5), _program(f, rough=True))
    metal = scene.add_material(c.PreviewSurface(diffuse_color=(0.9, 0.7, 0.4), roughness=0.3),
                               _program(f, metal=True, normal=True))
    coat = scene.add_material(c.PreviewSurface(diffuse_color=(0.5, 0.1, 0.1)), _program(f, colour=True, coat=True))
    glassy = scene.add_material(c.PreviewSurface(roughness=0.2), _program(f, colour=True, opacity=True))
    emitter = scene.add_material(c.PreviewSurface(diffuse_color=(0, 0, 0), use_specular_workflow=True,
                                                  specular_color=(0, 0, 0), emissive_color=(10, 9, 8)))

    def add(points, tris, materials, xform, prim_id, uvs=None, **kw):
        uvs = tx.uv_quad()[2] * 2 if uvs is None else uvs
        mesh = scene.add_mesh(points, tris, np.asarray(materials, np.uint32), uvs=uvs, primvars={"st": uvs}, **kw)
        scene.add_instance(mesh, xform, prim_id=prim_id)

    points, tris = scenes.quad(2.0)
    add(points, tris, [floor_m, rough_m], np.eye(4), 1)
    colors = np.array([[[1, 0, 0], [0, 1, 0], [0, 0, 1]]] * 2, np.float32)
    add(points, tris, [tinted, tinted], scenes.rotate_x(90) @ scenes.translate(0, 1, -1), 2, colors=colors)
    mp, mt, muv = tx.uv_quad(mirrored_halves=True)
    add(mp, mt, [bumpy, bumpy, bumpy_lambert, bumpy_lambert], _rotate_z(-90) @ scenes.translate(-1, 1, 0), 3,
        uvs=muv)
    add(points, tris, [tilted, bumpy], _rotate_z(90) @ scenes.translate(1, 1, 0), 4)
    add(points * 0.5, tris, [card, card], scenes.rotate_x(80) @ scenes.translate(0.2, 0.5, -0.3), 5)
    sp, st, sn = scenes.uv_sphere(0.25, rings=16)
    suv = _sphere_uvs(sp, st)
    for material, x, z in ((metal, -0.5, 0.1), (coat, 0.0, 0.3), (glassy, 0.5, 0.1), (floor_m, 0.0, -0.5)):
        add(sp, st, np.full(len(st), material), scenes.translate(x, 0.25, z), 6, uvs=suv, normals=sn)
    light_and_look(scene, light, emitter, lamp_prim_id=7)
    return scene


@pytest.mark.parametrize("light", ["quad", "rect", "sphere", "distant", "dome", "several"])
def test_textured_lanes_give_the_bits_of_one_path_at_a_time(tmp_path, light):
    scene = _textured_scene(light, tmp_path)
    one = _render(core, scene, 0)
    assert np.any(one["direct"] > 0) and np.any(one["indirect"] > 0)
    _assert_same_bits(one, _render(core, scene, 1))


@pytest.mark.parametrize("kw", [{"max_depth": 1}, {"clamp_indirect": 0.3, "seed": 3}, {"roulette_depth": 1}])
def test_textured_lanes_keep_the_bits_under_other_settings(tmp_path, kw):
    scene = _textured_scene("rect", tmp_path)
    _assert_same_bits(_render(core, scene, 0, **kw), _render(core, scene, 1, **kw))


def test_textured_lanes_keep_the_bits_in_tiles(tmp_path):
    scene = _textured_scene("sphere", tmp_path)
    whole = _render(core, scene, 1)
    tile = _render(core, scene, 1, window=(8, 5, 29, 22))
    for name, image in whole.items():
        assert image[5:22, 8:29].tobytes() == tile[name].tobytes(), name


def test_the_normal_map_shows_in_the_normal_aov_of_the_lanes(tmp_path):
    """The lanes' first-hit normal is the mapped one (not the wall's): the bumpy walls'
    normals vary, the flat ones' do not."""
    scene = _textured_scene("rect", tmp_path)
    normal = _render(core, scene, 1, samples=1)["normal"]
    # Column 2 (the left wall, normal-mapped, facing +X) against the floor's middle rows.
    left = normal[8:22, 1:4].reshape(-1, 3)
    assert np.std(left[:, 1]) > 0.05 and np.all(np.abs(np.linalg.norm(left, axis=-1) - 1) < 1e-3)


@pytest.mark.parametrize("light", ["rect", "dome"])
def test_the_avx512_build_gives_the_bits_of_the_baseline_build_on_textured_lanes(tmp_path, light):
    if not cpu_runs_avx512():
        pytest.skip("this CPU does not run x86-64-v4 code")
    if os.environ.get("TESSERA_CORE"):
        pytest.skip("TESSERA_CORE chooses the build this process imports")
    images = {}
    for build in ("baseline", "avx512"):
        code = (
            "import sys, numpy as np\n"
            "from pathlib import Path\n"
            "from tessera.renderer import _core as core\n"
            "from tests.core.test_path_stream_programs import _textured_scene\n"
            "from tests.core.test_path_stream import _render\n"
            f"assert core.__name__ == 'tessera.renderer._core_{build}'\n"
            f"np.savez(sys.argv[1], **_render(core, _textured_scene({light!r}, Path(sys.argv[2])), -1))\n"
        )
        out = tmp_path / f"{build}.npz"
        env = {**os.environ, "TESSERA_CORE": build}
        subprocess.run([sys.executable, "-c", code, str(out), str(tmp_path / build)], check=True, env=env,
                       cwd=REPO, timeout=300)
        with np.load(out) as data:
            images[build] = {name: data[name] for name in data.files}
    _assert_same_bits(images["baseline"], images["avx512"])
