"""OpenPbrBsdf's per-material constants (materials/openpbr.h OpenPbrConstants: the thin
film's 16 Fresnel values, the diffuse norm under them, the coat's return), computed once at
add_material when no program drives their inputs: the same bits as computing them at every
shading point, in BSDF queries and in renders; the inputs said to be per-point only do not
move them."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes
from .test_openpbr import _sphere_scene

MATERIALS = {
    "film_dielectric": dict(thin_film_weight=1.0, thin_film_thickness=0.5, specular_roughness=0.3),
    "film_smooth": dict(thin_film_weight=0.7, thin_film_thickness=0.8, specular_roughness=0.0,
                        base_color=(0.2, 0.3, 0.1)),
    "film_metal": dict(thin_film_weight=1.0, thin_film_thickness=0.35, base_metalness=1.0, base_color=(0.9, 0.6, 0.3),
                       specular_color=(0.8, 0.9, 1.0)),
    "film_under_coat": dict(thin_film_weight=1.0, coat_weight=0.8, coat_roughness=0.2, base_metalness=0.4),
    "coat": dict(coat_weight=1.0, coat_roughness=0.1, base_color=(0.8, 0.1, 0.1)),
    "coat_normal": dict(coat_weight=1.0, coat_roughness=0.3, coat_normal=(0.2, 0.0, 0.98), thin_film_weight=1.0),
}


def _pairs(n=3000, seed=2):
    rng = np.random.default_rng(seed)
    wo = rng.normal(size=(n, 3)).astype(np.float32)
    wi = rng.normal(size=(n, 3)).astype(np.float32)
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    return wo, wi, rng.random((n, 3), dtype=np.float32)


@pytest.mark.parametrize("name", list(MATERIALS))
def test_constants_once_give_the_bits_of_constants_at_every_point(name):
    mat = core.OpenPbrSurface(**MATERIALS[name])
    wo, wi, u = _pairs()
    np.testing.assert_array_equal(core.bsdf_eval(mat, wo, wi), core.bsdf_eval(mat, wo, wi, material_constants=False))
    np.testing.assert_array_equal(core.bsdf_pdf(mat, wo, wi), core.bsdf_pdf(mat, wo, wi, material_constants=False))
    np.testing.assert_array_equal(core.bsdf_albedo(mat, wo), core.bsdf_albedo(mat, wo, material_constants=False))
    for a, b in zip(core.bsdf_sample(mat, wo, u), core.bsdf_sample(mat, wo, u, material_constants=False)):
        np.testing.assert_array_equal(a, b)


def _program_scene(material: core.OpenPbrSurface, bind: str, value) -> core.Scene:
    """_sphere_scene's sphere with a program binding `bind` to the constant `value`."""
    prog = core.ShadingProgram()
    v = tuple(value) if isinstance(value, (tuple, list)) else (value,)
    prog.constant(0, tuple(float(x) for x in v) + (0.0,) * (4 - len(v)))
    prog.bind(bind, 0, 0)
    scene = core.Scene()
    m = scene.add_material(material, prog)
    points, tris, normals = scenes.uv_sphere(1.0, rings=48)
    mesh = scene.add_mesh(points, tris, np.full(len(tris), m, dtype=np.uint32), normals=normals, uvs=None)
    scene.add_instance(mesh, np.eye(4), prim_id=0)
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(1.0,) * 3, camera_visible=True))
    scene.add_light(core.Light(kind=core.LightKind.distant, radiance=(3, 3, 3), angle=5.0, xform=scenes.rotate_x(-50)))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 0, 4), focal_length=50))
    scene.commit()
    return scene


@pytest.mark.parametrize("bind,attr", [("thin_film_thickness", "thin_film_thickness"), ("coat_weight", "coat_weight"),
                                       ("normal", "normal")])
def test_render_with_constants_once_gives_the_bits_of_constants_per_point(bind, attr):
    """A program binding a constant-feeding input (thin_film_thickness, coat_weight) to the
    material's own value makes every point compute the constants; one binding a per-point
    input (normal) keeps them precomputed: all give the pixels of the plain material."""
    mat = core.OpenPbrSurface(thin_film_weight=1.0, thin_film_thickness=0.5, coat_weight=0.75, coat_roughness=0.2,
                              base_color=(0.7, 0.4, 0.2), base_metalness=0.3)
    s = scenes.settings(24, 24, samples=8, max_depth=6, seed=5)
    plain = scenes.render(_sphere_scene(mat), s, ["color", "albedo"])
    driven = scenes.render(_program_scene(mat, bind, getattr(mat, attr)), s, ["color", "albedo"])
    for aov in ("color", "albedo"):
        np.testing.assert_array_equal(plain.aovs[aov], driven.aovs[aov])


def _constants(mat):
    spec, metal, norm, ret = core.openpbr_constants(mat)
    return np.concatenate([spec.ravel(), metal.ravel(), np.array(norm), np.array(ret)])


BASE = dict(thin_film_weight=0.8, thin_film_thickness=0.45, coat_weight=0.7, coat_roughness=0.25, base_metalness=0.4,
            specular_roughness=0.35, base_color=(0.6, 0.5, 0.4))
# A value unlike BASE's (and the default) for each per-point input.
PERTURB_FLOAT, PERTURB_COLOUR, PERTURB_VECTOR = 0.37, (0.3, 0.6, 0.9), (0.3, 0.1, 0.95)


def test_per_point_inputs_do_not_move_the_constants_and_the_others_do():
    pointwise = set(core.openpbr_pointwise_inputs())
    assert {"normal", "coat_color", "fuzz_weight", "base_diffuse_roughness"} <= pointwise
    assert not {"thin_film_thickness", "base_color", "coat_weight", "specular_roughness"} & pointwise
    ref = _constants(core.OpenPbrSurface(**BASE))
    for name in pointwise:
        current = getattr(core.OpenPbrSurface(**BASE), name)
        if isinstance(current, bool):
            value = not current
        elif isinstance(current, float):
            value = PERTURB_FLOAT
        else:
            value = PERTURB_VECTOR if name in ("normal", "coat_normal", "tangent") else PERTURB_COLOUR
        np.testing.assert_array_equal(_constants(core.OpenPbrSurface(**{**BASE, name: value})), ref, err_msg=name)
    for name, value in (("thin_film_thickness", 0.7), ("base_color", (0.9, 0.2, 0.2)), ("coat_weight", 0.3),
                        ("specular_roughness", 0.6), ("coat_roughness", 0.5), ("specular_ior", 1.8)):
        assert not np.array_equal(_constants(core.OpenPbrSurface(**{**BASE, name: value})), ref), name
