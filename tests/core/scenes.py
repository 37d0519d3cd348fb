"""Scenes for the core's tests, built directly through renderer._core (no USD)."""

from __future__ import annotations

import numpy as np

from tessera.renderer import _core as core


def translate(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[3, :3] = (x, y, z)
    return m


def rotate_x(degrees: float) -> np.ndarray:
    """USD row-vector rotation about X."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, s, 0], [0, -s, c, 0], [0, 0, 0, 1]], dtype=np.float64)


def uv_sphere(radius: float = 1.0, rings: int = 64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, counter-clockwise (outward) triangles and per-corner smooth normals."""
    theta = np.linspace(0, np.pi, rings + 1)
    phi = np.linspace(0, 2 * np.pi, 2 * rings + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.cos(p), np.cos(t), -np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    w = 2 * rings + 1
    tris = []
    for i in range(rings):
        for j in range(2 * rings):
            a, b, c, d = i * w + j, i * w + j + 1, (i + 1) * w + j, (i + 1) * w + j + 1
            if i > 0:
                tris.append([a, c, b])
            if i < rings - 1:
                tris.append([b, c, d])
    tris = np.array(tris, dtype=np.uint32)
    normals = np.ascontiguousarray(unit[tris].astype(np.float32))
    return (unit * radius).astype(np.float32), tris, normals


def quad(size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A square in the XZ plane facing +Y."""
    h = size / 2
    points = np.array([[-h, 0, -h], [h, 0, -h], [h, 0, h], [-h, 0, h]], dtype=np.float32)
    return points, np.array([[0, 2, 1], [0, 3, 2]], dtype=np.uint32)


def lambert(albedo: float | tuple[float, float, float]) -> core.PreviewSurface:
    """A pure Lambertian surface: specular workflow with black F0."""
    rgb = (albedo,) * 3 if isinstance(albedo, (int, float)) else albedo
    return core.PreviewSurface(
        diffuse_color=rgb, use_specular_workflow=True, specular_color=(0, 0, 0)
    )


def add_mesh(scene: core.Scene, points, tris, material: int, normals=None, xform=None,
             double_sided: bool = True, prim_id: int = 0) -> int:
    mesh = scene.add_mesh(points, tris, np.full(len(tris), material, dtype=np.uint32), normals=normals)
    return scene.add_instance(mesh, np.eye(4) if xform is None else xform, prim_id=prim_id,
                              double_sided=double_sided)


def looking_down_camera(height: float, aperture: float, orthographic: bool = True) -> core.Camera:
    """A camera at (0, height, 0) looking along -Y (USD cameras look along -Z)."""
    xform = rotate_x(-90) @ translate(0, height, 0)
    return core.Camera(xform=xform, orthographic=orthographic, horizontal_aperture=aperture,
                       vertical_aperture=aperture, near=1e-3, far=1e4)


def settings(width: int = 32, height: int = 32, samples: int = 16, **kw) -> core.RenderSettings:
    return core.RenderSettings(width=width, height=height, samples=samples, **kw)


def render(scene: core.Scene, s: core.RenderSettings, aovs=("color",), window=None, **kw):
    window = window or (0, 0, s.width, s.height)
    return core.render(scene, s, window, list(aovs), **kw)


def facing_down(height: float, x: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Light transform at (x, height, z) whose -Z axis (UsdLux emission) points along -Y."""
    return rotate_x(-90) @ translate(x, height, z)
