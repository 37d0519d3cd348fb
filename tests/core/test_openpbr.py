"""The OpenPBR Surface BSDF (materials/openpbr.*): white furnaces per lobe and for the
whole stack, chi-square tests of each lobe's sampling against its pdf, reciprocity, the
PreviewSurface it reduces to, and renders of OpenPBR materials through a Scene."""

from __future__ import annotations

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes
from .test_bsdf import (
    _direction,
    _sample,
    check_reflection_is_reciprocal,
    check_sample_weight_is_value_over_pdf,
    chi_square_p_value,
)

MATERIALS = {
    "eon_rough_diffuse": dict(base_color=(0.7, 0.5, 0.3), base_diffuse_roughness=0.8, specular_weight=0.0),
    "default": dict(),
    "anisotropic_plastic": dict(specular_roughness=0.4, specular_roughness_anisotropy=0.7),
    "f82_metal": dict(
        base_metalness=1.0,
        base_color=(0.9, 0.6, 0.3),
        specular_color=(0.8, 0.9, 1.0),
        specular_roughness=0.35,
        specular_roughness_anisotropy=0.5,
    ),
    "rough_glass": dict(transmission_weight=1.0, specular_roughness=0.3),
    "thin_rough_glass": dict(transmission_weight=1.0, specular_roughness=0.3, geometry_thin_walled=True),
    "coated": dict(coat_weight=1.0, coat_roughness=0.25, base_color=(0.2, 0.4, 0.8)),
    "fuzz": dict(fuzz_weight=1.0, fuzz_roughness=0.5, base_color=(0.3, 0.3, 0.6)),
    "full_stack": dict(
        base_metalness=0.3,
        transmission_weight=0.3,
        coat_weight=0.5,
        coat_roughness=0.3,
        coat_color=(0.9, 0.8, 0.7),
        fuzz_weight=0.4,
        specular_roughness=0.5,
        base_diffuse_roughness=0.5,
        specular_roughness_anisotropy=0.3,
    ),
}
REFLECTIVE = [m for m in MATERIALS if m not in ("rough_glass",)]
CHI2_CASES = [(m, a) for m in MATERIALS for a in (10.0, 50.0, 80.0)] + [
    ("rough_glass", 130.0),
    ("thin_rough_glass", 160.0),
    ("full_stack", 120.0),
]
# Significance 1% over the whole family of chi-square tests (Bonferroni).
ALPHA = 0.01 / len(CHI2_CASES)


def _material(name: str, **overrides) -> core.OpenPbrSurface:
    return core.OpenPbrSurface(**{**MATERIALS[name], **overrides})


def _albedo(mat, theta: float, n: int = 200_000, seed: int = 5):
    """Directional albedo by sampling: the mean of f |cos| / pdf, and its standard error
    (summed in double: a float32 sum down the rows drifts by ~1e-3 over 200k samples)."""
    wi, weight, pdf, delta, ok = _sample(mat, _direction(theta), n, seed=seed)
    w = np.where(ok[:, None].astype(bool), weight.astype(np.float64), 0.0)
    return w.mean(axis=0), w.std(axis=0, ddof=1) / np.sqrt(n)


def test_every_parameter_has_its_openpbr_default():
    import MaterialX as mx

    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    nodedef = lib.getNodeDef("ND_open_pbr_surface_surfaceshader")
    s = core.OpenPbrSurface()
    checked = 0
    for inp in nodedef.getActiveInputs():
        name = inp.getName()
        if name.startswith("geometry_") and name not in ("geometry_opacity", "geometry_thin_walled"):
            continue  # normal, coat normal and tangent: tangent-space vectors here
        value = inp.getValue()
        ours = getattr(s, name)
        if isinstance(value, bool):
            assert ours == value, name
        elif isinstance(value, (int, float)):
            assert ours == pytest.approx(float(value), rel=1e-6), name
        else:
            assert tuple(ours) == pytest.approx(tuple(value), rel=1e-6), name
        checked += 1
    assert checked == 37
    assert tuple(s.normal) == (0, 0, 1) and tuple(s.tangent) == (1, 0, 0)


@pytest.mark.parametrize("name,theta", CHI2_CASES)
def test_sampling_matches_pdf_chi_square(name, theta):
    p_value, chi2 = chi_square_p_value(_material(name), _direction(theta), 200_000, int(theta * 1000) + len(name))
    assert p_value > ALPHA, f"{name} at {theta} deg: chi2={chi2:.1f}, p={p_value:.2e}"


@pytest.mark.parametrize("name", list(MATERIALS))
def test_sample_weight_is_value_over_pdf(name):
    check_sample_weight_is_value_over_pdf(_material(name))


@pytest.mark.parametrize("name", REFLECTIVE)
def test_reflection_is_reciprocal(name):
    check_reflection_is_reciprocal(_material(name), atol=1e-7)


def test_thin_walled_transmission_is_reciprocal():
    mat = _material("thin_rough_glass")
    rng = np.random.default_rng(4)
    a = rng.normal(size=(2000, 3)).astype(np.float32)
    b = rng.normal(size=(2000, 3)).astype(np.float32)
    a[:, 2] = np.abs(a[:, 2]) + 0.05
    b[:, 2] = -(np.abs(b[:, 2]) + 0.05)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    f_ab = core.bsdf_eval(mat, a, b) / np.abs(b[:, 2:3])
    f_ba = core.bsdf_eval(mat, b, a) / np.abs(a[:, 2:3])
    np.testing.assert_allclose(f_ab, f_ba, rtol=2e-5, atol=1e-7)


# White furnaces: directional albedo by 200k samples at three angles, Z = 5 (a false
# failure is rarer than 1e-6) plus the albedo tables' error where a lobe leans on one.
ANGLES = [0.0, 45.0, 75.0]
TABLE_ERROR = 1e-3


@pytest.mark.parametrize("roughness", [0.0, 0.4, 1.0])
@pytest.mark.parametrize("theta", ANGLES)
def test_white_furnace_eon_diffuse_keeps_all_energy(roughness, theta):
    """EON's multiple-scattering term makes a white base reflect everything, rough or not."""
    mat = core.OpenPbrSurface(base_color=(1, 1, 1), base_diffuse_roughness=roughness, specular_weight=0.0)
    mean, err = _albedo(mat, theta)
    assert np.all(np.abs(mean - 1) <= 5 * err + 2e-3), (mean, err)


@pytest.mark.parametrize("theta", ANGLES)
def test_white_furnace_specular_over_lambert_keeps_all_energy(theta):
    mat = core.OpenPbrSurface(base_color=(1, 1, 1), specular_roughness=0.5)
    mean, err = _albedo(mat, theta)
    assert np.all(np.abs(mean - 1) <= 5 * err + TABLE_ERROR), (mean, err)


@pytest.mark.parametrize("theta", ANGLES)
def test_white_furnace_smooth_glass_keeps_all_energy(theta):
    """A smooth dielectric entered from outside: F + (1 - F) / eta^2 of radiance, all of
    its energy; thin-walled, F + (1 - F) exactly."""
    solid = core.OpenPbrSurface(transmission_weight=1.0, specular_roughness=0.0)
    thin = core.OpenPbrSurface(transmission_weight=1.0, specular_roughness=0.0, geometry_thin_walled=True)
    c = np.cos(np.radians(theta))
    eta = 1.5
    sin_t = np.sqrt(1 - c * c) / eta
    ct = np.sqrt(1 - sin_t**2)
    F = 0.5 * (((eta * c - ct) / (eta * c + ct)) ** 2 + ((c - eta * ct) / (c + eta * ct)) ** 2)
    mean, err = _albedo(solid, theta)
    assert np.all(np.abs(mean - (F + (1 - F) / eta**2)) <= 5 * err + 1e-4), (mean, F)
    mean, err = _albedo(thin, theta)
    np.testing.assert_allclose(mean, 1.0, rtol=0, atol=1e-5)


NO_GAIN = {
    "metal_white": dict(base_metalness=1.0, base_color=(1, 1, 1), specular_roughness=0.6),
    "metal_f82_tinted": dict(
        base_metalness=1.0, base_color=(1, 1, 1), specular_color=(0.5, 0.8, 1.0), specular_roughness=0.3
    ),
    "rough_glass": dict(transmission_weight=1.0, specular_roughness=0.5),
    "thin_rough_glass": dict(transmission_weight=1.0, specular_roughness=0.5, geometry_thin_walled=True),
    "coat_over_white": dict(base_color=(1, 1, 1), coat_weight=1.0, coat_roughness=0.2),
    "smooth_coat_over_white": dict(base_color=(1, 1, 1), coat_weight=1.0, coat_roughness=0.0),
    "fuzz_over_white": dict(base_color=(1, 1, 1), fuzz_weight=1.0, fuzz_roughness=0.3),
    # Charlie's lobe alone reflects 1.32 at grazing when this smooth: normalised (sheen.h).
    "smooth_fuzz_over_white": dict(base_color=(1, 1, 1), fuzz_weight=1.0, fuzz_roughness=0.0),
    "full_stack_white": dict(
        base_color=(1, 1, 1),
        base_metalness=0.3,
        transmission_weight=0.3,
        coat_weight=0.5,
        coat_roughness=0.3,
        fuzz_weight=0.4,
        specular_roughness=0.5,
        base_diffuse_roughness=0.5,
        specular_roughness_anisotropy=0.5,
        subsurface_weight=0.2,
        subsurface_color=(1, 1, 1),
    ),
}
# The lowest directional albedo each may have, from the model's known losses, measured
# over these angles with 100k samples (docs/materials.md): single-scattering GGX (metal at
# roughness 0.6 keeps 0.80 at 45 degrees, as PreviewSurface's metal does), F82's tint
# dipping the grazing reflectance (0.54 at 85 degrees), solid glass's 1/eta^2 radiance
# scale on the refracted part (0.46: radiance, not energy), the coat's and the fuzz's
# (1 - E(wo)) (1 - E(wi)) coupling (0.90 and 0.84), the whole stack 0.79.
FLOOR = {
    "metal_white": 0.75,
    "metal_f82_tinted": 0.5,
    "rough_glass": 0.42,
    "thin_rough_glass": 0.8,
    "coat_over_white": 0.87,
    "smooth_coat_over_white": 0.87,
    "fuzz_over_white": 0.8,
    "smooth_fuzz_over_white": 0.5,
    "full_stack_white": 0.75,
}


@pytest.mark.parametrize("name", list(NO_GAIN))
@pytest.mark.parametrize("theta", ANGLES + [85.0])
def test_white_furnace_never_gains_energy(name, theta):
    mean, err = _albedo(core.OpenPbrSurface(**NO_GAIN[name]), theta)
    assert np.all(mean <= 1 + 5 * err + TABLE_ERROR), (mean, err)
    assert np.all(mean >= FLOOR[name]), mean


def test_geometry_opacity_passes_the_rest_straight_through():
    mat = core.OpenPbrSurface(base_color=(1, 1, 1), specular_weight=0.0, geometry_opacity=0.3)
    wo = _direction(40.0)
    wi, weight, pdf, delta, ok = _sample(mat, wo, 100_000, seed=9)
    through = delta.astype(bool)
    assert abs(through.mean() - 0.7) < 5 * np.sqrt(0.21 / 1e5)
    np.testing.assert_allclose(wi[through], np.broadcast_to(-wo, wi[through].shape), atol=1e-6)
    mean = np.where(ok[:, None].astype(bool), weight, 0.0).mean(axis=0)
    np.testing.assert_allclose(mean, 1.0, atol=5e-3)


PREVIEW_EQUIVALENTS = [
    (
        dict(base_color=(0.6, 0.3, 0.2), specular_roughness=0.45, specular_ior=1.5),
        dict(diffuse_color=(0.6, 0.3, 0.2), roughness=0.45, ior=1.5),
    ),
    (
        dict(base_color=(0.9, 0.6, 0.3), base_metalness=1.0, specular_roughness=0.3),
        dict(diffuse_color=(0.9, 0.6, 0.3), metallic=1.0, roughness=0.3),
    ),
]


@pytest.mark.parametrize("openpbr,preview", PREVIEW_EQUIVALENTS)
def test_base_and_specular_alone_equal_the_preview_surface(openpbr, preview):
    """With every other lobe off, OpenPBR's base is UsdPreviewSurface's metallic workflow:
    the same values and the same sampling density, to float rounding (two formulations of
    the GGX D: measured within 2.3e-5 relative at the metal's peak)."""
    a, b = core.OpenPbrSurface(**openpbr), core.PreviewSurface(**preview)
    rng = np.random.default_rng(8)
    wo = rng.normal(size=(3000, 3)).astype(np.float32)
    wi = rng.normal(size=(3000, 3)).astype(np.float32)
    wo[:, 2] = np.abs(wo[:, 2]) + 0.02
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    np.testing.assert_allclose(core.bsdf_eval(a, wo, wi), core.bsdf_eval(b, wo, wi), rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(core.bsdf_pdf(a, wo, wi), core.bsdf_pdf(b, wo, wi), rtol=1e-4, atol=1e-7)


# --- through a Scene -------------------------------------------------------------------


def _sphere_scene(material, light_radiance=1.0, sun=True):
    scene = core.Scene()
    m = scene.add_material(material)
    points, tris, normals = scenes.uv_sphere(1.0, rings=48)
    mesh = scene.add_mesh(points, tris, np.full(len(tris), m, dtype=np.uint32), normals=normals, uvs=None)
    scene.add_instance(mesh, np.eye(4), prim_id=0)
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(light_radiance,) * 3, camera_visible=True))
    if sun:
        scene.add_light(
            core.Light(kind=core.LightKind.distant, radiance=(3, 3, 3), angle=5.0, xform=scenes.rotate_x(-50))
        )
    scene.set_camera(core.Camera(xform=scenes.translate(0, 0, 4), focal_length=50))
    scene.commit()
    return scene


def _assert_images_agree(a: np.ndarray, b: np.ndarray, samples_a, samples_b) -> None:
    """Two renders of the same expectation: their difference's mean over pixels is zero
    within Z = 5 of its standard error (pixels are independent estimates)."""
    d = (a - b).reshape(-1)
    assert abs(d.mean()) <= 5 * d.std(ddof=1) / np.sqrt(d.size) + 1e-6, (d.mean(), d.std())


@pytest.mark.parametrize("openpbr,preview", PREVIEW_EQUIVALENTS)
def test_render_of_base_only_openpbr_matches_preview_surface(openpbr, preview):
    s = scenes.settings(40, 40, samples=32, max_depth=6, seed=3)
    a = scenes.render(_sphere_scene(core.OpenPbrSurface(**openpbr)), s, ["color", "albedo", "normal"])
    s2 = scenes.settings(40, 40, samples=32, max_depth=6, seed=11)
    b = scenes.render(_sphere_scene(core.PreviewSurface(**preview)), s2, ["color", "albedo", "normal"])
    # Pixels the sphere covers in both (edge pixels' coverage differs with the seed).
    hit = (a.aovs["color"][..., 3] == 1) & (b.aovs["color"][..., 3] == 1)
    assert hit.sum() > 300
    _assert_images_agree(a.aovs["color"][hit][:, :3], b.aovs["color"][hit][:, :3], 32, 32)
    # With the same seed the first hits are the same points: the normal AOV is the same
    # and the albedo AOV the same estimate (to the rounding of the two BSDFs).
    c = scenes.render(_sphere_scene(core.PreviewSurface(**preview)), s, ["color", "albedo", "normal"])
    np.testing.assert_array_equal(a.aovs["normal"], c.aovs["normal"])
    np.testing.assert_allclose(a.aovs["albedo"], c.aovs["albedo"], rtol=1e-4, atol=1e-6)


def test_white_furnace_render_of_a_white_openpbr_sphere_returns_the_dome():
    mat = core.OpenPbrSurface(base_color=(1, 1, 1), specular_roughness=0.5, base_diffuse_roughness=0.5)
    r = scenes.render(_sphere_scene(mat, 0.5, sun=False), scenes.settings(40, 40, samples=32, max_depth=32), ["color"])
    color = r.aovs["color"]
    hit = color[..., 3] == 1
    v = color[hit][:, :3].reshape(-1)
    # The Kelemen coupling over a rough EON base is not exact: within 2%.
    assert abs(v.mean() - 0.5) <= 5 * v.std(ddof=1) / np.sqrt(v.size) + 0.01, v.mean()
    assert r.nan_count == 0


def test_full_stack_openpbr_sphere_renders_without_gain_or_nans():
    mat = core.OpenPbrSurface(**NO_GAIN["full_stack_white"])
    r = scenes.render(
        _sphere_scene(mat, 0.5, sun=False), scenes.settings(32, 32, samples=32, max_depth=32), ["color", "albedo"]
    )
    color = r.aovs["color"]
    hit = color[..., 3] == 1
    v = color[hit][:, :3].reshape(-1)
    assert r.nan_count == 0
    assert v.mean() <= 0.5 + 5 * v.std(ddof=1) / np.sqrt(v.size), v.mean()
    assert v.mean() > 0.3
    albedo = r.aovs["albedo"][hit][:, :3]
    assert np.all(albedo > 0.3) and np.all(albedo <= 1.0 + 1e-5)


def test_openpbr_emission_is_luminance_times_colour():
    scene = core.Scene()
    m = scene.add_material(
        core.OpenPbrSurface(
            emission_luminance=3.0, emission_color=(1.0, 0.5, 0.25), base_weight=0.0, specular_weight=0.0
        )
    )
    points, tris = scenes.quad(4.0)
    scenes.add_mesh(scene, points, tris, m)
    scene.set_camera(scenes.looking_down_camera(2.0, 10.0))
    scene.commit()
    r = scenes.render(scene, scenes.settings(8, 8, samples=4), ["color"])
    np.testing.assert_allclose(r.aovs["color"][..., :3], np.broadcast_to((3.0, 1.5, 0.75), (8, 8, 3)), rtol=1e-5)
    # The emitter is a light: next-event estimation finds it from a diffuse floor below.
    assert scene.light_count == 2


def test_program_binds_openpbr_parameters_by_name():
    constant = core.OpenPbrSurface(base_color=(0.2, 0.5, 0.7), specular_roughness=0.6)
    prog = core.ShadingProgram()
    prog.constant(0, (0.2, 0.5, 0.7, 1.0))
    prog.constant(1, (0.6, 0.0, 0.0, 0.0))
    prog.bind("base_color", 0, 0)
    prog.bind("specular_roughness", 1, 0)
    s = scenes.settings(24, 24, samples=8, seed=2)
    a = scenes.render(_sphere_scene(constant), s, ["color"]).aovs["color"]
    scene = core.Scene()
    m = scene.add_material(core.OpenPbrSurface(), prog)
    points, tris, normals = scenes.uv_sphere(1.0, rings=48)
    scenes.add_mesh(scene, points, tris, m, normals)
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(1, 1, 1), camera_visible=True))
    scene.add_light(core.Light(kind=core.LightKind.distant, radiance=(3, 3, 3), angle=5.0, xform=scenes.rotate_x(-50)))
    scene.set_camera(core.Camera(xform=scenes.translate(0, 0, 4), focal_length=50))
    scene.commit()
    b = scenes.render(scene, s, ["color"]).aovs["color"]
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


def test_program_on_openpbr_rejects_preview_surface_names():
    prog = core.ShadingProgram()
    prog.constant(0, (1, 1, 1, 1))
    prog.bind("diffuseColor", 0, 0)
    with pytest.raises(ValueError, match="names no OpenPBR parameter"):
        core.Scene().add_material(core.OpenPbrSurface(), prog)
    # The same program is fine on a PreviewSurface.
    core.Scene().add_material(core.PreviewSurface(), prog)


# --- bit identity ------------------------------------------------------------------------

OPENPBR_IN_BOX = dict(
    base_color=(0.6, 0.2, 0.1),
    coat_weight=0.6,
    coat_roughness=0.2,
    fuzz_weight=0.3,
    base_metalness=0.2,
    specular_roughness_anisotropy=0.4,
    geometry_opacity=0.8,
)


def _box_with_openpbr(core_module):
    """tests/core/test_path_stream.py's box with its glossy sphere made OpenPBR and its
    glass sphere OpenPBR glass."""
    from .test_path_stream import _box_scene

    scene = _box_scene(core_module)
    scene.set_material(2, core_module.OpenPbrSurface(**OPENPBR_IN_BOX))
    scene.set_material(3, core_module.OpenPbrSurface(transmission_weight=1.0, specular_roughness=0.1))
    scene.commit()
    return scene


def test_the_stream_gives_the_bits_of_one_path_at_a_time_with_openpbr():
    from .test_path_stream import _assert_same_bits, _render

    scene = _box_with_openpbr(core)
    _assert_same_bits(_render(core, scene, 0), _render(core, scene, 1))


def test_the_avx512_build_gives_the_bits_of_the_baseline_build_with_openpbr(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    from tessera.renderer.core_build import cpu_runs_avx512

    from .test_path_stream import _assert_same_bits

    if not cpu_runs_avx512():
        pytest.skip("this CPU does not run x86-64-v4 code")
    if os.environ.get("TESSERA_CORE"):
        pytest.skip("TESSERA_CORE chooses the build this process imports")
    repo = Path(__file__).resolve().parents[2]
    out = {}
    for build in ("baseline", "avx512"):
        path = tmp_path / f"{build}.npz"
        code = (
            "import sys\nimport numpy as np\nfrom tessera.renderer import _core as core\n"
            "from tests.core.test_openpbr import _box_with_openpbr\n"
            "from tests.core.test_path_stream import _render\n"
            f"assert core.__name__ == 'tessera.renderer._core_{build}'\n"
            "np.savez(sys.argv[1], **_render(core, _box_with_openpbr(core), -1))\n"
        )
        env = {**os.environ, "TESSERA_CORE": build}
        subprocess.run([sys.executable, "-c", code, str(path)], check=True, env=env, cwd=repo, timeout=300)
        with np.load(path) as data:
            out[build] = {name: data[name] for name in data.files}
    _assert_same_bits(out["baseline"], out["avx512"])


def test_a_program_driving_openpbr_emission_makes_its_triangles_lights():
    prog = core.ShadingProgram()
    prog.constant(0, (2.0, 1.0, 0.5, 1.0))
    prog.bind("emission_color", 0, 0)
    scene = core.Scene()
    m = scene.add_material(core.OpenPbrSurface(emission_luminance=1.5, base_weight=0.0, specular_weight=0.0), prog)
    points, tris = scenes.quad(4.0)
    scenes.add_mesh(scene, points, tris, m)
    scene.set_camera(scenes.looking_down_camera(2.0, 10.0))
    scene.commit()
    assert scene.light_count == 2
    r = scenes.render(scene, scenes.settings(8, 8, samples=4), ["color"])
    np.testing.assert_allclose(r.aovs["color"][..., :3], np.broadcast_to((3.0, 1.5, 0.75), (8, 8, 3)), rtol=1e-5)


def test_set_material_switches_kinds_both_ways():
    preview = core.PreviewSurface(diffuse_color=(0.6, 0.3, 0.2), roughness=0.45)
    s = scenes.settings(24, 24, samples=8, seed=4)
    expected = scenes.render(_sphere_scene(preview), s, ["color"]).aovs["color"]
    scene = _sphere_scene(core.OpenPbrSurface(base_color=(0.1, 0.9, 0.1), coat_weight=1.0))
    scene.set_material(0, preview)
    scene.commit()
    np.testing.assert_array_equal(scenes.render(scene, s, ["color"]).aovs["color"], expected)
    scene.set_material(0, core.OpenPbrSurface(base_color=(0.6, 0.3, 0.2), specular_roughness=0.45))
    scene.commit()
    again = scenes.render(scene, s, ["color"]).aovs["color"]
    np.testing.assert_allclose(again, expected, rtol=1e-4, atol=1e-5)


def test_extreme_parameters_give_finite_non_negative_values():
    """Random materials from the parameters' corners (0, 1, index-matched IORs, thin or
    not): samples, values, densities and albedos stay finite and non-negative."""
    rng = np.random.default_rng(0)
    floats = [
        "base_weight",
        "base_diffuse_roughness",
        "base_metalness",
        "specular_weight",
        "specular_roughness",
        "specular_roughness_anisotropy",
        "transmission_weight",
        "subsurface_weight",
        "fuzz_weight",
        "fuzz_roughness",
        "coat_weight",
        "coat_roughness",
        "coat_roughness_anisotropy",
        "coat_darkening",
        "geometry_opacity",
    ]
    colours = ["base_color", "specular_color", "transmission_color", "coat_color", "fuzz_color", "subsurface_color"]
    for _ in range(150):
        kw = {f: float(rng.choice([0.0, 1.0, rng.random()])) for f in floats}
        kw["specular_ior"] = float(rng.choice([1.0, 0.5, 1.5, 3.0, rng.uniform(0.3, 4)]))
        kw["coat_ior"] = float(rng.choice([1.0, 1.6, 3.0]))
        kw["geometry_thin_walled"] = bool(rng.random() < 0.3)
        kw.update({c: tuple(float(x) for x in rng.choice([0.0, 0.5, 1.0], 3)) for c in colours})
        mat = core.OpenPbrSurface(**kw)
        wo = rng.normal(size=(500, 3)).astype(np.float32)
        wo /= np.linalg.norm(wo, axis=1, keepdims=True)
        wi, weight, pdf, delta, ok = core.bsdf_sample(mat, wo, rng.random((500, 3), dtype=np.float32))
        for name, values in (
            ("weight", weight),
            ("pdf", pdf),
            ("f", core.bsdf_eval(mat, wo, wi)),
            ("bsdf_pdf", core.bsdf_pdf(mat, wo, wi)),
            ("albedo", core.bsdf_albedo(mat, wo)),
        ):
            assert np.all(np.isfinite(values)) and np.all(values >= 0), (name, kw)
