"""Shading programs (shading/program.cpp): what add_material rejects, primvars read by
interned name, normal maps (a flat one changes nothing; mirrored uvs and tangents of
handedness -1 tilt the mirrored way), cut-outs evaluated in Embree's filters (shadows
too), and the bit identities (stream == one path at a time, tiles == frame) with
textured materials in the scene."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes
from . import textures as tx
from .test_path_stream import AOVS, _assert_same_bits, _box_scene, _render


def _program_error(build) -> str:
    prog = core.ShadingProgram()
    build(prog)
    scene = core.Scene()
    with pytest.raises(ValueError) as e:
        scene.add_material(core.PreviewSurface(), prog)
    return str(e.value)


def test_add_material_names_the_bad_instruction():
    msg = _program_error(lambda p: (p.primvar(0, "st", (0, 0, 0, 0)), p.transform2d(1, 5, 0, (1, 1), (0, 0))))
    assert "instruction 1 (transform2d)" in msg and "register 5" in msg and "before it is written" in msg
    msg = _program_error(lambda p: (p.primvar(0, "st", (0, 0, 0, 0)), p.texture(1, 0, 3, (1,) * 4, (0,) * 4,
                                                                                 (0,) * 4)))
    assert "instruction 1 (texture)" in msg and "texture 3" in msg
    msg = _program_error(lambda p: (p.constant(0, (1, 1, 1, 1)), p.bind("diffuse_colour", 0, 0)))
    assert "diffuse_colour" in msg and "diffuseColor" in msg
    msg = _program_error(lambda p: (p.constant(64, (1, 1, 1, 1)),))
    assert "instruction 0 (constant)" in msg and "64" in msg
    msg = _program_error(lambda p: (p.constant(0, (1, 1, 1, 1)), p.bind("diffuseColor", 0, 2)))
    assert "components 2..4" in msg
    msg = _program_error(lambda p: p.bind("roughness", 7, 0))
    assert "register 7" in msg
    with pytest.raises(ValueError, match="wrap mode 'wobble'"):
        core.ShadingProgram().add_texture("x.tx", "wobble", "black")


def _vertex_colour_quad(program, surface):
    scene = core.Scene()
    m = scene.add_material(surface, program)
    points, tris = scenes.quad(2.0)
    colors = np.array([[[1, 0, 0], [0, 1, 0], [0, 0, 1]], [[1, 0, 0], [1, 1, 0], [0, 1, 0]]], np.float32)
    mesh = scene.add_mesh(points, tris, np.full(2, m, np.uint32), colors=colors,
                          primvars={"displayColor": colors, "other": colors[..., :1].copy()})
    scene.add_instance(mesh, np.eye(4))
    scene.add_light(core.Light(kind=core.LightKind.distant, radiance=(2, 2, 2), angle=0,
                               xform=scenes.rotate_x(-70)))
    tx.looking_down(scene)
    scene.commit()
    return scene


def test_a_primvar_drives_the_diffuse_colour_as_display_color_does():
    prog = core.ShadingProgram()
    prog.primvar(3, "displayColor", (0, 0, 0, 1))
    prog.bind("diffuseColor", 3, 0)
    s = scenes.settings(16, 16, samples=2, max_depth=2, path_stream=0)
    textured = tx.render_color(_vertex_colour_quad(prog, scenes.lambert(0.5)), s)
    surface = scenes.lambert(0.5)
    surface.use_vertex_color = True
    reference = tx.render_color(_vertex_colour_quad(None, surface), s)
    assert reference[..., :3].max() > 0.1
    assert textured.tobytes() == reference.tobytes()


def test_missing_primvars_and_components_take_the_fallback():
    # "other" has one component: (v, fallback y, fallback z); "absent" is all fallback.
    prog = core.ShadingProgram()
    prog.primvar(0, "other", (9, 0.25, 0.5, 1))
    prog.bind("emissiveColor", 0, 0)
    got = tx.render_color(_vertex_colour_quad(prog, tx.emissive_black()), tx.point_settings(8))
    assert np.all(got[..., 1] == 0.25) and np.all(got[..., 2] == 0.5) and got[..., 0].max() <= 1
    prog = core.ShadingProgram()
    prog.primvar(0, "absent", (0.125, 0.25, 0.5, 1))
    prog.bind("emissiveColor", 0, 0)
    got = tx.render_color(_vertex_colour_quad(prog, tx.emissive_black()), tx.point_settings(8))
    assert np.all(got[..., :3] == (0.125, 0.25, 0.5))


def _normal_map_scene(tn, mirrored: bool, tangents=None, flat_program=True):
    """A lit quad whose `normal` comes from a constant tangent-space normal map texel tn
    (written to a float texture, mapped with the spec's scale 2 / bias -1)."""
    scene = core.Scene()
    prog = None
    if tn is not None:
        prog = core.ShadingProgram()
        tex = prog.add_texture(str(_normal_map_scene.path(tn)), "repeat", "repeat")
        prog.primvar(0, "st", (0, 0, 0, 0))
        prog.texture(1, 0, tex, (2, 2, 2, 1), (-1, -1, -1, 0), (0, 0, 1, 1))
        prog.bind("normal", 1, 0)
    m = scene.add_material(scenes.lambert(0.6), prog)
    points, tris, uvs = tx.uv_quad(mirrored_halves=mirrored)
    mesh = scene.add_mesh(points, tris, np.full(len(tris), m, np.uint32), uvs=uvs, primvars={"st": uvs},
                          tangents=tangents)
    scene.add_instance(mesh, np.eye(4))
    scene.add_light(core.Light(kind=core.LightKind.distant, radiance=(2, 2, 2), angle=0,
                               xform=scenes.rotate_x(-60)))
    tx.looking_down(scene)
    scene.commit()
    return scene


@pytest.fixture(autouse=True)
def _normal_map_files(tmp_path):
    def path(tn):
        p = tmp_path / f"n_{'_'.join(f'{v:.3f}' for v in tn)}.tx"
        if not p.exists():
            texel = (np.array(tn, np.float32) + 1) / 2
            tx.write_texture(p, np.broadcast_to(texel, (8, 8, 3)))
        return p
    _normal_map_scene.path = path


def test_a_flat_normal_map_changes_nothing():
    s = scenes.settings(16, 16, samples=4, max_depth=3, path_stream=0)
    flat = scenes.render(_normal_map_scene((0, 0, 1), False), s, aovs=AOVS)
    none = scenes.render(_normal_map_scene(None, False), s, aovs=AOVS)
    for name in AOVS:
        assert np.asarray(flat.aovs[name]).tobytes() == np.asarray(none.aovs[name]).tobytes(), name


def _mirrored_tangents(w_left: float) -> np.ndarray:
    # Per corner (xyz, w) for tx.uv_quad(mirrored_halves=True): the left triangles' s runs
    # along -X, the right ones' along +X; handedness w_left on the left, +1 on the right.
    t = np.zeros((4, 3, 4), np.float32)
    t[:2] = (-1, 0, 0, w_left)
    t[2:] = (1, 0, 0, 1)
    return t


@pytest.mark.parametrize("tangents", [None, "mikktspace"])
def test_mirrored_uvs_tilt_the_normal_the_mirrored_way(tangents):
    # Tilted along the tangent (+s): the mapped normals of the two halves lean apart in x.
    # Tilted along the bitangent (+t, which is not mirrored): both lean the same way in z.
    a = np.sin(np.radians(30))
    c = np.cos(np.radians(30))
    tan = _mirrored_tangents(-1.0) if tangents else None
    s = tx.point_settings(16)
    along_s = np.asarray(scenes.render(_normal_map_scene((a, 0, c), True, tan), s, aovs=["normal"]).aovs["normal"])
    along_t = np.asarray(scenes.render(_normal_map_scene((0, a, c), True, tan), s, aovs=["normal"]).aovs["normal"])
    left, right = (slice(None), slice(0, 8)), (slice(None), slice(8, 16))
    np.testing.assert_allclose(along_s[right][..., 0], a, atol=1e-5)
    np.testing.assert_allclose(along_s[left][..., 0], -a, atol=1e-5)
    # +t is up in the image, which is world -Z (tests/core/textures.py).
    np.testing.assert_allclose(along_t[right][..., 2], -a, atol=1e-5)
    np.testing.assert_allclose(along_t[left][..., 2], -a, atol=1e-5)
    np.testing.assert_allclose(along_t[..., 1], c, atol=1e-5)


def test_tangents_handedness_is_read_from_w():
    # The same tangents with w = +1 on the mirrored half: its bitangent now points the
    # other way, and the +t tilt follows it.
    a = np.sin(np.radians(30))
    s = tx.point_settings(16)
    got = np.asarray(scenes.render(_normal_map_scene((0, a, np.cos(np.radians(30))), True, _mirrored_tangents(1.0)),
                                   s, aovs=["normal"]).aovs["normal"])
    np.testing.assert_allclose(got[:, :8, 2], a, atol=1e-5)
    np.testing.assert_allclose(got[:, 8:, 2], -a, atol=1e-5)


def _disk_alpha(size: int) -> np.ndarray:
    i = (np.arange(size) + 0.5) / size - 0.5
    inside = (i[:, None] ** 2 + i[None, :] ** 2) < 0.4 ** 2
    img = np.ones((size, size, 4), np.float32)
    img[..., 3] = inside
    return img


def test_a_cutout_card_casts_the_shadow_of_its_alpha(tmp_path):
    # A card (a disk of alpha 1 in a square of alpha 0, opacityThreshold 0.5) 0.5 above a
    # floor, a sun at 60 degrees: its shadow lands beside it, seen straight down.
    path = tx.write_texture(tmp_path / "disk.tx", _disk_alpha(64))
    scene = core.Scene()
    prog = core.ShadingProgram()
    tex = prog.add_texture(str(path), "clamp", "clamp")
    prog.primvar(0, "st", (0, 0, 0, 0))
    prog.texture(1, 0, tex, (1, 1, 1, 1), (0, 0, 0, 0), (1, 1, 1, 1))
    prog.bind("opacity", 1, 3)
    card_surface = scenes.lambert(0.2)
    card_surface.opacity_threshold = 0.5
    card = scene.add_material(card_surface, prog)
    floor = scene.add_material(scenes.lambert(0.5))
    points, tris, uvs = tx.uv_quad()
    size = 0.6
    mesh = scene.add_mesh(points * (size / 2), tris, np.full(2, card, np.uint32), uvs=uvs, primvars={"st": uvs})
    scene.add_instance(mesh, scenes.translate(-0.5, 0.5, 0))
    ground = scene.add_mesh(*scenes.quad(4.0), np.full(2, floor, np.uint32))
    scene.add_instance(ground, np.eye(4))
    # The sun's light travels along (sin 60, -cos 60, 0): -Z turned down, then 60 degrees
    # about Z.
    sun = np.array([[0.5, np.sqrt(3) / 2, 0, 0], [-np.sqrt(3) / 2, 0.5, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    scene.add_light(core.Light(kind=core.LightKind.distant, radiance=(1, 1, 1), angle=0,
                               xform=scenes.rotate_x(-90) @ sun))
    tx.looking_down(scene)
    scene.commit()
    n = 64
    got = tx.render_color(scene, tx.point_settings(n, max_depth=1))[..., 0]
    x = -1 + (np.arange(n) + 0.5) * 2 / n
    X, Z = np.meshgrid(x, x)
    # Where the sun's direction (pointing from the floor to the sun) reaches the card's plane.
    d = np.array([-np.sqrt(3) / 2, 0.5, 0.0])  # toward the sun
    cx, cz = X + d[0] / d[1] * 0.5, Z
    in_square = (np.abs(cx + 0.5) < size / 2) & (np.abs(cz) < size / 2)
    in_disk = ((cx + 0.5) ** 2 + cz ** 2) < (0.4 * size) ** 2
    seen_card = (np.abs(X + 0.5) < size / 2) & (np.abs(Z) < size / 2)
    seen_disk = ((X + 0.5) ** 2 + Z ** 2) < (0.4 * size) ** 2
    lit = got.max()
    # Away from the disk's edge (a pixel's width), every floor pixel is lit or dark as
    # the alpha says, including those under the card's transparent corners.
    step = 2 / n
    edge = np.abs(np.sqrt((cx + 0.5) ** 2 + cz ** 2) - 0.4 * size) < 1.5 * step
    seen_edge = np.abs(np.sqrt((X + 0.5) ** 2 + Z ** 2) - 0.4 * size) < 1.5 * step
    floor_px = ~(seen_card & (seen_disk | seen_edge)) & ~edge
    dark = got < 0.5 * lit
    assert np.all(dark[floor_px & in_disk])
    assert not np.any(dark[floor_px & ~in_disk])
    # The shadow's area is the disk's (pi r^2), not the square's.
    shadow_fraction = dark[in_square & ~seen_card].mean()
    print(f"shadowed fraction of the card's square shadow: {shadow_fraction:.3f} (disk {np.pi * 0.16:.3f})")
    assert abs(shadow_fraction - np.pi * 0.16) < 0.06


def _textured_box(tmp_path):
    scene = _box_scene(core)
    path = tx.write_texture(tmp_path / "checker.tx", np.kron((np.indices((8, 8)).sum(0) % 2)[:, :, None],
                                                             np.ones((8, 8, 3))).astype(np.float32) * 0.8 + 0.1)
    prog = core.ShadingProgram()
    tex = prog.add_texture(str(path), "repeat", "repeat")
    prog.primvar(0, "st", (0, 0, 0, 0))
    prog.texture(1, 0, tex, (1, 1, 1, 1), (0, 0, 0, 0), (0.5, 0.5, 0.5, 1))
    prog.bind("diffuseColor", 1, 0)
    prog.bind("roughness", 1, 1)
    m = scene.add_material(scenes.lambert(0.5), prog)
    points, tris, uvs = tx.uv_quad()
    mesh = scene.add_mesh(points * 0.4, tris, np.full(2, m, np.uint32), uvs=uvs, primvars={"st": uvs})
    scene.add_instance(mesh, scenes.rotate_x(60) @ scenes.translate(0.3, 0.8, 0.2), prim_id=9)
    scene.commit()
    return scene


def test_the_stream_gives_the_bits_of_one_path_with_textured_materials(tmp_path):
    scene = _textured_box(tmp_path)
    _assert_same_bits(_render(core, scene, 0), _render(core, scene, 1))


def test_tiles_are_the_frame_with_textured_materials(tmp_path):
    scene = _textured_box(tmp_path)
    whole = _render(core, scene, -1)
    tile = _render(core, scene, -1, window=(8, 5, 29, 22))
    for name in AOVS:
        assert whole[name][5:22, 8:29].tobytes() == tile[name].tobytes(), name


def _emitter_scene(emitters):
    """A floor lit by emissive quads only: `emitters` is a list of (x0, x1, program or
    None, constant emission) strips of a 1 x 1 lamp 1.0 above the floor, facing down."""
    scene = core.Scene()
    floor = scene.add_material(scenes.lambert(0.5))
    ground = scene.add_mesh(*scenes.quad(4.0), np.full(2, floor, np.uint32))
    scene.add_instance(ground, np.eye(4))
    for x0, x1, prog, emission in emitters:
        surface = scenes.lambert(0.0)
        surface.emissive_color = emission
        m = scene.add_material(surface, prog)
        points = np.array([[x0, 0, -0.5], [x1, 0, -0.5], [x1, 0, 0.5], [x0, 0, 0.5]], np.float32)
        tris = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)  # facing -Y
        s = (points[:, 0] + 0.5)
        uvs = np.array([[(s[i], 1 - (points[i][2] + 0.5)) for i in tri] for tri in tris], np.float32)
        mesh = scene.add_mesh(points, tris, np.full(2, m, np.uint32), uvs=uvs, primvars={"st": uvs})
        scene.add_instance(mesh, scenes.translate(0, 1.0, 0), double_sided=False)
    scene.set_camera(core.Camera(xform=scenes.rotate_x(-90) @ scenes.translate(0, 0.9, 0), focal_length=8,
                                 near=1e-3))
    scene.commit()
    return scene


def test_a_constant_emission_map_lights_as_the_constant_emitter(tmp_path):
    # Next-event estimation samples the textured triangles with the same power and
    # radiance as the constant ones: the same bits.
    path = tx.write_texture(tmp_path / "e.tx", np.full((16, 16, 3), 2.0, np.float32))
    prog = tx.st_texture_program(path, "clamp", "clamp")
    s = scenes.settings(16, 16, samples=8, max_depth=2, path_stream=0)
    textured = _emitter_scene([(-0.5, 0.5, prog, (0, 0, 0))])
    constant = _emitter_scene([(-0.5, 0.5, None, (2, 2, 2))])
    assert textured.light_count == constant.light_count == 2
    a, b = tx.render_color(textured, s), tx.render_color(constant, s)
    assert a[..., 0].max() > 0.1
    assert a.tobytes() == b.tobytes()


def test_a_two_tone_emission_map_lights_as_two_constant_emitters(tmp_path):
    # Left half of the lamp 4, right half 1: against two constant strips (different light
    # selection, the same expectation), the floor's mean agrees within 4 standard errors.
    img = np.ones((16, 16, 3), np.float32)
    img[:, :8] = 4.0
    path = tx.write_texture(tmp_path / "two.tx", img)
    prog = tx.st_texture_program(path, "clamp", "clamp")
    s = scenes.settings(24, 24, samples=64, max_depth=1, path_stream=0)
    textured = tx.render_color(_emitter_scene([(-0.5, 0.5, prog, (0, 0, 0))]), s)[..., 0]
    split = tx.render_color(_emitter_scene([(-0.5, 0.0, None, (4, 4, 4)), (0.0, 0.5, None, (1, 1, 1))]), s)[..., 0]
    diff = textured - split
    se = diff.std() / np.sqrt(diff.size)
    print(f"floor means: textured {textured.mean():.4f}, two strips {split.mean():.4f}, se {se:.4f}")
    assert abs(diff.mean()) < 4 * se + 1e-6
    # The left of the floor is the brighter, as the map's left half is.
    assert textured[:, :8].mean() > 1.5 * textured[:, 16:].mean()


def _grazing_mirror(tilt_away: float) -> float:
    """Mean radiance of a smooth white metal floor under a white dome (radiance 1), seen at
    10 degrees above the horizon, its normal input tilted away from the camera."""
    s = core.Scene()
    mat = core.PreviewSurface(diffuse_color=(1, 1, 1), metallic=1.0, roughness=0.05,
                              normal=(0.0, float(np.sin(tilt_away)), float(np.cos(tilt_away))))
    m = s.add_material(mat)
    points = np.array([(-50, 0, 50), (50, 0, 50), (50, 0, -50), (-50, 0, -50)], np.float32)
    tris = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
    uvs = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], np.float32)[tris]  # +t along -Z: away
    s.add_instance(s.add_mesh(points, tris, np.full(2, m, np.uint32), uvs=uvs), np.eye(4))
    s.add_light(core.Light(kind=core.LightKind.dome, radiance=(1, 1, 1)))
    s.set_camera(core.Camera(xform=scenes.rotate_x(-10) @ scenes.translate(0, 1, 5), orthographic=True,
                             horizontal_aperture=10, vertical_aperture=10))
    s.commit()
    r = core.render(s, core.RenderSettings(width=8, height=8, samples=16, max_depth=2), (0, 0, 8, 8), ["color"])
    return float(r.aovs["color"][..., :3].mean())


def test_a_normal_that_would_mirror_the_view_into_the_surface_is_bent_not_black():
    """A smooth mirror whose mapped normal faces away from a grazing view reflects the
    dome, as it does without the map (radiance about 1), instead of losing its specular
    samples below the surface (about 0 before the normal was bent)."""
    flat = _grazing_mirror(0.0)
    tilted = _grazing_mirror(np.radians(30))
    assert flat > 0.9, flat
    assert tilted > 0.9 * flat, (flat, tilted)
