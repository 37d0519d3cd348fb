"""The gprims (Sphere, Cube, Cylinder, Cone, Capsule, Plane) tessellated into triangle
meshes in object space, with analytic normals and a (u, v) `st`, finely enough to look
round at film resolution (a sphere: 96 x 48 quads).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tessera.renderer._usd import Usd, UsdGeom
from tessera.renderer.delegate.mesh.reader import MeshGeometry
from tessera.renderer.delegate.mesh.topology import (
    PrimSkipped,
    Topology,
    TopologyChanged,
    inherited_primvar,
    triangulate,
)

GPRIM_TYPES = (UsdGeom.Sphere, UsdGeom.Cube, UsdGeom.Cylinder, UsdGeom.Cone,
               UsdGeom.Capsule, UsdGeom.Plane)
# Segments around / along round gprims: ~9K triangles for a sphere, smooth silhouettes.
ROUND_SEGMENTS = 96
SPHERE_RINGS = 48


def _axis_frame(axis: str) -> np.ndarray:
    """Rows map a local Z-up frame to the gprim's axis (USD's X, Y or Z)."""
    if axis == "X":
        return np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=np.float64)
    if axis == "Y":
        return np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
    return np.eye(3)


@dataclass
class Tessellation:
    """An indexed triangle mesh with per-vertex normals and st."""

    points: np.ndarray  # (N, 3) float64
    normals: np.ndarray  # (N, 3)
    uvs: np.ndarray  # (N, 2)
    triangles: np.ndarray  # (T, 3) int64, CCW seen from outside

    def transformed(self, frame: np.ndarray) -> Tessellation:
        return Tessellation(self.points @ frame, self.normals @ frame, self.uvs, self.triangles)


def _grid_triangles(rows: int, cols: int, offset: int = 0) -> np.ndarray:
    """Two CCW triangles per cell of a (rows+1) x (cols+1) vertex grid, u along cols."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    v00 = offset + r * (cols + 1) + c
    v01 = v00 + 1
    v10 = v00 + cols + 1
    v11 = v10 + 1
    tris = np.stack([np.stack([v00, v01, v11], -1), np.stack([v00, v11, v10], -1)], axis=2)
    return tris.reshape(-1, 3)


def _revolve(profile: np.ndarray, profile_normals: np.ndarray, v: np.ndarray,
             segments: int = ROUND_SEGMENTS) -> Tessellation:
    """Surface of revolution about +Z of a profile given as (radius, z) rows from bottom
    to top, with (nr, nz) normals; u goes around counter-clockwise seen from +Z."""
    u = np.linspace(0.0, 1.0, segments + 1)
    phi = 2.0 * math.pi * u
    cos, sin = np.cos(phi), np.sin(phi)
    rad, z = profile[:, 0][:, None], profile[:, 1][:, None]
    nr, nz = profile_normals[:, 0][:, None], profile_normals[:, 1][:, None]
    points = np.stack([rad * cos, rad * sin, np.broadcast_to(z, (rad * cos).shape)], -1)
    normals = np.stack([nr * cos, nr * sin, np.broadcast_to(nz, (rad * cos).shape)], -1)
    uv = np.stack(np.broadcast_arrays(u[None, :], v[:, None]), -1)
    rows = len(profile) - 1
    return Tessellation(points.reshape(-1, 3), normals.reshape(-1, 3), uv.reshape(-1, 2),
                        _grid_triangles(rows, segments))


def _disk(radius: float, z: float, up: bool, segments: int = ROUND_SEGMENTS) -> Tessellation:
    """A flat cap as a triangle fan around a center vertex."""
    phi = 2.0 * math.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(phi), radius * np.sin(phi), np.full(segments, z)], -1)
    points = np.vstack([[0.0, 0.0, z], ring])
    normals = np.tile([0.0, 0.0, 1.0 if up else -1.0], (segments + 1, 1))
    uvs = np.vstack([[0.5, 0.5], 0.5 + 0.5 * np.stack([np.cos(phi), np.sin(phi)], -1)])
    i = np.arange(segments)
    j = (i + 1) % segments
    tris = np.stack([np.zeros(segments, dtype=np.int64), i + 1, j + 1], -1)
    if not up:
        tris = tris[:, [0, 2, 1]]
    return Tessellation(points, normals, uvs, tris)


def _merge(parts: list[Tessellation]) -> Tessellation:
    offset = 0
    tris = []
    for part in parts:
        tris.append(part.triangles + offset)
        offset += len(part.points)
    return Tessellation(np.vstack([p.points for p in parts]), np.vstack([p.normals for p in parts]),
                        np.vstack([p.uvs for p in parts]), np.vstack(tris))


def tessellate_sphere(radius: float) -> Tessellation:
    theta = np.linspace(-0.5 * math.pi, 0.5 * math.pi, SPHERE_RINGS + 1)  # latitude
    profile_n = np.stack([np.cos(theta), np.sin(theta)], -1)
    profile_n[0] = (0.0, -1.0)
    profile_n[-1] = (0.0, 1.0)
    profile = profile_n * radius
    profile[0, 0] = profile[-1, 0] = 0.0
    return _revolve(profile, profile_n, (theta - theta[0]) / math.pi)


def tessellate_cylinder(radius_bottom: float, radius_top: float, height: float,
                        caps: bool = True) -> Tessellation:
    """A (truncated) cone/cylinder along Z from -height/2 to height/2."""
    h = 0.5 * height
    slope = radius_bottom - radius_top  # normal tilts up as the radius shrinks
    length = math.hypot(height, slope) or 1.0
    n = np.array([height / length, slope / length])
    profile = np.array([[radius_bottom, -h], [radius_top, h]])
    side = _revolve(profile, np.array([n, n]), np.array([0.0, 1.0]))
    parts = [side]
    if caps and radius_bottom > 0:
        parts.append(_disk(radius_bottom, -h, up=False))
    if caps and radius_top > 0:
        parts.append(_disk(radius_top, h, up=True))
    return _merge(parts)


def tessellate_capsule(radius_bottom: float, radius_top: float, height: float) -> Tessellation:
    """A cylinder of `height` (excluding the caps) with hemispherical ends (the USD
    Capsule: total length height + 2 radius)."""
    h = 0.5 * height
    half = SPHERE_RINGS // 2
    lat_b = np.linspace(-0.5 * math.pi, 0.0, half + 1)
    lat_t = np.linspace(0.0, 0.5 * math.pi, half + 1)
    nb = np.stack([np.cos(lat_b), np.sin(lat_b)], -1)
    nt = np.stack([np.cos(lat_t), np.sin(lat_t)], -1)
    pb = nb * radius_bottom + [0.0, -h]
    pt = nt * radius_top + [0.0, h]
    pb[0, 0] = 0.0
    pt[-1, 0] = 0.0
    profile = np.vstack([pb, pt])
    normals = np.vstack([nb, nt])
    normals[0] = (0.0, -1.0)
    normals[-1] = (0.0, 1.0)
    z = profile[:, 1]
    v = (z - z[0]) / ((z[-1] - z[0]) or 1.0)
    return _revolve(profile, normals, v)


def tessellate_cube(size: float) -> Tessellation:
    h = 0.5 * size
    parts = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u_axis = np.zeros(3)
            u_axis[(axis + 1) % 3] = 1.0
            v_axis = np.cross(n, u_axis)
            corners = np.array([
                n * h - u_axis * h - v_axis * h, n * h + u_axis * h - v_axis * h,
                n * h + u_axis * h + v_axis * h, n * h - u_axis * h + v_axis * h])
            parts.append(Tessellation(corners, np.tile(n, (4, 1)),
                                      np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64),
                                      np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)))
    return _merge(parts)


def tessellate_plane(width: float, length: float) -> Tessellation:
    """USD Plane with axis Z: width along X, length along Y, facing +Z."""
    w, h = 0.5 * width, 0.5 * length
    points = np.array([[-w, -h, 0], [w, -h, 0], [w, h, 0], [-w, h, 0]], dtype=np.float64)
    return Tessellation(points, np.tile([0.0, 0.0, 1.0], (4, 1)),
                        np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64),
                        np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64))


def _get(attr: Usd.Attribute, time: Usd.TimeCode, default):
    value = attr.Get(time) if attr else None
    return default if value is None else value


def _plane_frame(axis: str) -> np.ndarray:
    """Plane's axis is its normal: map local Z to it keeping (width, length) on the
    remaining axes in order (X: Y,Z; Y: Z,X... as UsdGeomPlane's extent computation)."""
    if axis == "X":
        return np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]], dtype=np.float64)
    if axis == "Y":
        return np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=np.float64)
    return np.eye(3)


def _drop_degenerate(t: Tessellation) -> Tessellation:
    """Remove the zero-area triangles a revolved profile has at its poles."""
    p = t.points
    area2 = np.linalg.norm(np.cross(p[t.triangles[:, 1]] - p[t.triangles[:, 0]],
                                    p[t.triangles[:, 2]] - p[t.triangles[:, 0]]), axis=1)
    scale = float(np.abs(p).max()) if len(p) else 0.0
    keep = area2 > 1e-12 * max(scale * scale, 1e-30)
    return Tessellation(t.points, t.normals, t.uvs, t.triangles[keep])


def tessellate_gprim(prim: Usd.Prim, time: Usd.TimeCode) -> Tessellation:
    """The tessellation of a gprim at a time, in its object space."""
    return _drop_degenerate(_tessellate_gprim(prim, time))


def _tessellate_gprim(prim: Usd.Prim, time: Usd.TimeCode) -> Tessellation:
    if prim.IsA(UsdGeom.Sphere):
        return tessellate_sphere(float(_get(UsdGeom.Sphere(prim).GetRadiusAttr(), time, 1.0)))
    if prim.IsA(UsdGeom.Cube):
        return tessellate_cube(float(_get(UsdGeom.Cube(prim).GetSizeAttr(), time, 2.0)))
    if prim.IsA(UsdGeom.Plane):
        plane = UsdGeom.Plane(prim)
        t = tessellate_plane(float(_get(plane.GetWidthAttr(), time, 2.0)),
                             float(_get(plane.GetLengthAttr(), time, 2.0)))
        return t.transformed(_plane_frame(str(_get(plane.GetAxisAttr(), time, "Z"))))
    if prim.IsA(UsdGeom.Cone):
        cone = UsdGeom.Cone(prim)
        t = tessellate_cylinder(float(_get(cone.GetRadiusAttr(), time, 1.0)), 0.0,
                                float(_get(cone.GetHeightAttr(), time, 2.0)))
        return t.transformed(_axis_frame(str(_get(cone.GetAxisAttr(), time, "Z"))))
    if prim.IsA(UsdGeom.Cylinder) or prim.GetTypeName() == "Cylinder_1":
        radius = _get(prim.GetAttribute("radius"), time, 1.0)
        bottom = float(_get(prim.GetAttribute("radiusBottom"), time, radius))
        top = float(_get(prim.GetAttribute("radiusTop"), time, radius))
        t = tessellate_cylinder(bottom, top, float(_get(prim.GetAttribute("height"), time, 2.0)))
        return t.transformed(_axis_frame(str(_get(prim.GetAttribute("axis"), time, "Z"))))
    if prim.IsA(UsdGeom.Capsule) or prim.GetTypeName() == "Capsule_1":
        radius = _get(prim.GetAttribute("radius"), time, 0.5)
        bottom = float(_get(prim.GetAttribute("radiusBottom"), time, radius))
        top = float(_get(prim.GetAttribute("radiusTop"), time, radius))
        t = tessellate_capsule(bottom, top, float(_get(prim.GetAttribute("height"), time, 1.0)))
        return t.transformed(_axis_frame(str(_get(prim.GetAttribute("axis"), time, "Z"))))
    raise PrimSkipped(f"{prim.GetTypeName()} is not a gprim Tessera tessellates")


def is_gprim(prim: Usd.Prim) -> bool:
    return any(prim.IsA(t) for t in GPRIM_TYPES) or prim.GetTypeName() in ("Cylinder_1", "Capsule_1")


GPRIM_PARAMS = ("radius", "radiusTop", "radiusBottom", "height", "size", "width", "length", "axis")


class GprimReader:
    """A gprim read as a MeshGeometry, so the scene treats it like any mesh."""

    tessellated = True  # its st is its own (tessellation); other primvars only constant

    def __init__(self, prim: Usd.Prim):
        self.prim = prim
        self.gprim = UsdGeom.Gprim(prim)
        self.primvars = UsdGeom.PrimvarsAPI(prim)

    def _param_attrs(self) -> list[Usd.Attribute]:
        return [a for a in (self.prim.GetAttribute(n) for n in GPRIM_PARAMS) if a]

    def points_vary(self) -> bool:
        return any(a.ValueMightBeTimeVarying() for a in self._param_attrs())

    def structure_attrs(self) -> list[Usd.Attribute]:
        attrs = [self.gprim.GetDoubleSidedAttr(), self.gprim.GetOrientationAttr()]
        for name in ("displayColor", "displayOpacity"):
            pv = self.primvars.GetPrimvar(name)
            if pv:
                attrs.append(pv.GetAttr())
        if self.prim.GetAttribute("axis"):
            attrs.append(self.prim.GetAttribute("axis"))
        return attrs

    def read(self, time: Usd.TimeCode) -> MeshGeometry:
        t = tessellate_gprim(self.prim, time)
        left = self.gprim.GetOrientationAttr().Get(time) == UsdGeom.Tokens.leftHanded
        tris = t.triangles[:, [0, 2, 1]] if left else t.triangles
        counts = np.full(len(tris), 3, dtype=np.int64)
        topo = triangulate(counts, tris.reshape(-1), len(t.points), False)
        normals = t.normals[topo.corner_point].astype(np.float32)
        uvs = t.uvs[topo.corner_point].astype(np.float32)
        warnings: list[str] = []
        color_attr, constant, opacity = None, None, None
        dc = inherited_primvar(self.primvars, "displayColor")
        if dc is not None:
            values = np.asarray(dc.ComputeFlattened(time), dtype=np.float32).reshape(-1, 3)
            if dc.GetInterpolation() != "constant" and len(values) > 1:
                warnings.append("non-constant displayColor on a gprim: its first value is used")
            if len(values) and np.all(np.isfinite(values[0])):
                constant = (float(values[0, 0]), float(values[0, 1]), float(values[0, 2]))
                color_attr = dc.GetAttr()
        do = inherited_primvar(self.primvars, "displayOpacity")
        if do is not None:
            values = do.ComputeFlattened(time)
            if values is not None and len(values):
                opacity = float(values[0])
        return MeshGeometry(t.points.astype(np.float32), topo, normals, uvs, None, color_attr,
                            constant, opacity, bool(self.gprim.GetDoubleSidedAttr().Get(time)), warnings,
                            False)

    def read_points(self, time: Usd.TimeCode, topo: Topology,
                    recompute_normals: bool) -> tuple[np.ndarray, np.ndarray | None]:
        geometry = self.read(time)
        if geometry.topo.point_count != topo.point_count:
            raise TopologyChanged("tessellation changes over time")
        return geometry.points, geometry.normals
