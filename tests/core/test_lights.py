"""Every UsdLux light's output against its analytic irradiance.

A white Lambertian plane (albedo 1, no specular) under one light, seen by a tiny
orthographic camera: the pixels' radiance is E / pi, where E is the irradiance at the
origin, which the formulas below give exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tessera.renderer import _core as core

from . import scenes


def _receiver_radiance(light: core.Light | None = None, extra=None, samples: int = 256) -> tuple[float, float]:
    scene = core.Scene()
    white = scene.add_material(scenes.lambert(1.0))
    points, tris = scenes.quad(200.0)
    scenes.add_mesh(scene, points, tris, white)
    if light is not None:
        scene.add_light(light)
    if extra:
        extra(scene)
    scene.set_camera(scenes.looking_down_camera(0.5, aperture=0.01))
    scene.commit()
    r = scenes.render(scene, scenes.settings(8, 8, samples=samples, max_depth=1), ["color"])
    rgb = r.aovs["color"][..., 0].reshape(-1)
    return float(rgb.mean()), float(rgb.std(ddof=1) / math.sqrt(rgb.size))


# float32 rounding: the sum of 256 samples alone may be off by 256 ulps (1.5e-5), and the
# sampling arithmetic adds its own; this bounds it where the estimate has no variance
# (a delta light) or nearly none.
FLOAT32_ROUNDING = 1e-4


def _check(measured: tuple[float, float], irradiance: float) -> None:
    """Within Z = 5 standard errors (a false failure is rarer than 1e-6)."""
    mean, stderr = measured
    expected = irradiance / math.pi
    assert abs(mean - expected) <= 5 * stderr + FLOAT32_ROUNDING * expected, (mean, expected, stderr)


def cylinder_irradiance(radius: float, length: float, d: float, radiance: float) -> float:
    """Irradiance at the origin from a cylinder along X at height d: the integral of
    L cos(theta) cos(theta') / r^2 over its lateral surface, by the midpoint rule."""
    n_x, n_phi = 4000, 2000
    x = (np.arange(n_x) + 0.5) / n_x * length - length / 2
    phi = (np.arange(n_phi) + 0.5) / n_phi * 2 * np.pi
    X, P = np.meshgrid(x, phi, indexing="ij")
    normal = np.stack([np.zeros_like(X), np.cos(P), np.sin(P)], -1)
    q = np.stack([X, d + radius * np.cos(P), radius * np.sin(P)], -1)
    r2 = (q**2).sum(-1)
    w = q / np.sqrt(r2)[..., None]
    cos_receiver = np.maximum(0, w[..., 1])
    cos_light = np.maximum(0, -(w * normal).sum(-1))
    dA = (length / n_x) * (2 * np.pi / n_phi) * radius
    return float((radiance * cos_receiver * cos_light / r2 * dA).sum())


def rect_irradiance(radiance: float, width: float, height: float, d: float) -> float:
    """Parallel rectangle centred above the point at distance d (four corner form factors)."""
    a, b = width / 2 / d, height / 2 / d
    fa, fb = math.sqrt(1 + a * a), math.sqrt(1 + b * b)
    corner = (a / fa * math.atan(b / fa) + b / fb * math.atan(a / fb)) / (2 * math.pi)
    return math.pi * radiance * 4 * corner


def test_sphere_light():
    light = core.Light(kind=core.LightKind.sphere, xform=scenes.translate(0, 2, 0), radiance=(3, 3, 3), radius=0.5)
    _check(_receiver_radiance(light), math.pi * 3 * 0.5**2 / 2**2)


def test_sphere_light_treated_as_point_keeps_its_far_field():
    light = core.Light(kind=core.LightKind.sphere, xform=scenes.translate(0, 2, 0), radiance=(3, 3, 3),
                       radius=0.5, treat_as_point=True)
    _check(_receiver_radiance(light), math.pi * 3 * 0.5**2 / 2**2)


@pytest.mark.parametrize("radius", [0.1, 0.4])
def test_normalized_sphere_light_power_does_not_depend_on_radius(radius):
    light = core.Light(kind=core.LightKind.sphere, xform=scenes.translate(0, 2, 0), radiance=(8, 8, 8),
                       radius=radius, normalize=True)
    # L = 8 / (4 pi r^2): E = pi L r^2 / d^2 = 8 / (4 d^2)
    _check(_receiver_radiance(light), 8 / (4 * 2**2))


def test_sphere_light_scaled_by_its_transform():
    xform = np.diag([2.0, 2.0, 2.0, 1.0]) @ scenes.translate(0, 3, 0)
    light = core.Light(kind=core.LightKind.sphere, xform=xform, radiance=(1, 1, 1), radius=0.5)
    _check(_receiver_radiance(light), math.pi * 1 * 1.0**2 / 3**2)


@pytest.mark.parametrize("width,height,d", [(1.0, 1.0, 1.0), (2.0, 0.5, 0.7), (0.2, 0.2, 3.0)])
def test_rect_light(width, height, d):
    light = core.Light(kind=core.LightKind.rect, xform=scenes.facing_down(d), radiance=(2, 2, 2),
                       width=width, height=height)
    _check(_receiver_radiance(light), rect_irradiance(2, width, height, d))


def test_rect_light_emits_from_one_side_only():
    light = core.Light(kind=core.LightKind.rect, xform=scenes.rotate_x(90) @ scenes.translate(0, 1, 0),
                       radiance=(2, 2, 2))
    mean, _ = _receiver_radiance(light, samples=16)
    assert mean == 0.0


def test_normalized_rect_light():
    light = core.Light(kind=core.LightKind.rect, xform=scenes.facing_down(1.5), radiance=(4, 4, 4),
                       width=2, height=0.5, normalize=True)
    _check(_receiver_radiance(light), rect_irradiance(4 / (2 * 0.5), 2, 0.5, 1.5))


def test_disk_light():
    light = core.Light(kind=core.LightKind.disk, xform=scenes.facing_down(1.2), radiance=(5, 5, 5), radius=0.6)
    _check(_receiver_radiance(light), math.pi * 5 * 0.6**2 / (0.6**2 + 1.2**2))


def test_cylinder_light():
    radius, length, d, L = 0.2, 3.0, 1.0, 2.0
    light = core.Light(kind=core.LightKind.cylinder, xform=scenes.translate(0, d, 0), radiance=(L, L, L),
                       radius=radius, length=length)
    _check(_receiver_radiance(light), cylinder_irradiance(radius, length, d, L))


def test_delta_distant_light_irradiance_is_its_radiance_times_cosine():
    tilt = scenes.rotate_x(-60)  # emission axis 30 degrees from straight down
    light = core.Light(kind=core.LightKind.distant, xform=tilt, radiance=(2, 2, 2), angle=0.0)
    _check(_receiver_radiance(light, samples=16), 2 * math.cos(math.radians(30)))


@pytest.mark.parametrize("normalize", [False, True])
def test_distant_light_with_angle(normalize):
    tilt = scenes.rotate_x(-60)
    angle = 10.0
    light = core.Light(kind=core.LightKind.distant, xform=tilt, radiance=(2, 2, 2), angle=angle,
                       normalize=normalize)
    cone = math.pi * math.sin(math.radians(angle / 2)) ** 2
    normal_incidence = 2.0 if normalize else 2.0 * cone
    _check(_receiver_radiance(light), normal_incidence * math.cos(math.radians(30)))


def test_dome_light():
    light = core.Light(kind=core.LightKind.dome, radiance=(0.7, 0.7, 0.7))
    _check(_receiver_radiance(light), math.pi * 0.7)


def test_emissive_mesh_is_a_light():
    def add_emitter(scene):
        m = scene.add_material(core.PreviewSurface(diffuse_color=(0, 0, 0), emissive_color=(2, 2, 2)))
        points, tris = scenes.quad(1.0)
        # Faces +Y by winding; flipped over so that it faces the receiver.
        scenes.add_mesh(scene, points, tris, m, xform=scenes.rotate_x(180) @ scenes.translate(0, 1, 0),
                        double_sided=False)

    _check(_receiver_radiance(None, extra=add_emitter), rect_irradiance(2, 1, 1, 1))


def test_diffuse_multiplier_scales_diffuse_response():
    light = core.Light(kind=core.LightKind.disk, xform=scenes.facing_down(1.2), radiance=(5, 5, 5), radius=0.6,
                       diffuse=0.25)
    _check(_receiver_radiance(light), 0.25 * math.pi * 5 * 0.6**2 / (0.6**2 + 1.2**2))


def test_several_lights_add_up():
    def add_second(scene):
        scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(0.2, 0.2, 0.2)))

    light = core.Light(kind=core.LightKind.sphere, xform=scenes.translate(0, 2, 0), radiance=(3, 3, 3), radius=0.5)
    _check(_receiver_radiance(light, extra=add_second), math.pi * 3 * 0.25 / 4 + math.pi * 0.2)


@pytest.mark.parametrize("kind,kw", [
    ("sphere", dict(radius=0.5)),
    ("rect", dict(width=1.0, height=0.6)),
])
def test_light_sampling_pdf_matches_light_pdf(kind, kw):
    """sample_light's density equals light_pdf's for the same direction."""
    xform = scenes.facing_down(1.5, x=0.3)
    light = core.Light(kind=getattr(core.LightKind, kind), xform=xform, radiance=(1, 1, 1), **kw)
    rng = np.random.default_rng(1)
    n = 2000
    p = np.zeros((n, 3), np.float32)
    u = rng.random((n, 2), dtype=np.float32)
    wi, Li, pdf, dist = core.light_sample(light, p, u)
    ok = pdf > 0
    assert ok.mean() > 0.99
    pdf2 = core.light_pdf(light, p[ok], np.ascontiguousarray(wi[ok]))
    # The same float32 expressions either way: equal up to rounding (1e-5 is some 80 ulps;
    # measured: equal).
    np.testing.assert_allclose(pdf2, pdf[ok], rtol=1e-5, atol=0)


def test_cylinder_light_treated_as_line_keeps_its_far_field():
    """Far from the light, the line lights like the cylinder it replaces: each matches its
    own analytic irradiance, and those differ by 0.7% at this distance."""
    radius, length, d, L = 0.05, 1.0, 6.0, 40.0

    def light(line):
        return core.Light(kind=core.LightKind.cylinder, xform=scenes.translate(0, d, 0), radiance=(L, L, L),
                          radius=radius, length=length, treat_as_point=line)

    cylinder, line = _receiver_radiance(light(False)), _receiver_radiance(light(True))
    # Analytic far field of the line: integral of 2 r L sin(theta) cos(theta_r) / r^2 dx.
    x = (np.arange(20000) + 0.5) / 20000 * length - length / 2
    r2 = x**2 + d**2
    sin_t = d / np.sqrt(r2)
    irradiance = float((2 * radius * L * sin_t * (d / np.sqrt(r2)) / r2).sum() * length / 20000)
    _check(line, irradiance)
    _check(cylinder, cylinder_irradiance(radius, length, d, L))


@pytest.mark.parametrize("visible", [True, False])
def test_camera_rays_see_area_lights_only_when_camera_visible(visible):
    # Camera rays are traced in packets (the user-geometry callback gets many rays at
    # once); 21 samples leave a partial last packet. A sphere light fills the middle of
    # an orthographic view over a dome: there the pixels show the light's radiance when
    # it is camera-visible, plus the dome behind it (lights do not stop rays, see
    # docs/rendering.md), and only the dome when it is not.
    scene = core.Scene()
    scene.add_light(core.Light(kind=core.LightKind.sphere, xform=scenes.translate(0, 0, 0), radiance=(3, 3, 3),
                               radius=1.0, camera_visible=visible))
    scene.add_light(core.Light(kind=core.LightKind.dome, radiance=(0.25, 0.25, 0.25), camera_visible=True))
    scene.set_camera(scenes.looking_down_camera(5.0, aperture=30.0))
    scene.commit()
    r = scenes.render(scene, scenes.settings(12, 12, samples=21), ["color", "alpha"])
    rgb = r.aovs["color"][..., :3]
    centre, corner = rgb[5:7, 5:7], rgb[0, 0]
    np.testing.assert_allclose(centre, 3.25 if visible else 0.25, rtol=1e-5)
    np.testing.assert_allclose(corner, 0.25, rtol=1e-5)
