"""Per-corner tangents for normal maps, MikkTSpace-like (the convention glTF-derived USD
assets are baked in): B = w * cross(N, T).

Each triangle's tangent and bitangent come from its positions and uvs (dP/du, dP/dv,
weighted by the triangle's uv-space area); they are summed over the triangles that share
a vertex, where a vertex is a (point, uv, normal, uv handedness) combination, as
MikkTSpace splits vertices: so uv seams and mirrored halves are never averaged across.
The sum is made orthogonal to the vertex normal (Gram-Schmidt) and normalised; w is +1,
or -1 where the uv triangle is mirrored (bitangent opposite to cross(N, T)).
"""

from __future__ import annotations

import numpy as np


def _normalise(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    length = np.sqrt(np.einsum("...i,...i->...", v, v))
    ok = length > 1e-20
    out = np.divide(v, length[..., None], out=np.zeros_like(v), where=ok[..., None])
    return out, ok


def _any_perpendicular(n: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each unit normal (for corners without uv extent)."""
    axis = np.where((np.abs(n[:, 0]) < 0.9)[:, None], np.array([1.0, 0.0, 0.0]),
                    np.array([0.0, 1.0, 0.0]))
    t = axis - n * np.einsum("ij,ij->i", axis, n)[:, None]
    return _normalise(t)[0]


def _vertex_ids(points: np.ndarray, uv: np.ndarray, normals: np.ndarray,
                sign: np.ndarray) -> np.ndarray:
    """An id per corner, equal for corners with the same point, uv (float32 bits), normal
    (float32 bits) and handedness: a 64-bit hash of the fields, then one 1-D unique (a
    sort of integers; sorting the rows themselves costs ten times more). Two different
    vertices share a hash with probability ~ n^2 / 2^65 (1e-7 for two million corners)."""
    fields = [np.asarray(points, dtype=np.uint64)]
    for column in np.concatenate([uv.astype(np.float32), normals.astype(np.float32)], 1).T:
        fields.append(np.ascontiguousarray(column).view(np.uint32).astype(np.uint64))
    fields.append((sign < 0).astype(np.uint64))
    h = np.zeros(len(points), dtype=np.uint64)
    with np.errstate(over="ignore"):
        for f in fields:  # splitmix64 over the running hash and each field
            h = (h ^ f) + np.uint64(0x9E3779B97F4A7C15)
            h = (h ^ (h >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            h = (h ^ (h >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            h = h ^ (h >> np.uint64(31))
    return np.unique(h, return_inverse=True)[1].reshape(-1)


def corner_tangents(corner_points: np.ndarray, corner_positions: np.ndarray,
                    uvs: np.ndarray, normals: np.ndarray | None) -> np.ndarray:
    """float32 (T, 3, 4) tangents (xyz) and handedness (w = +-1) per triangle corner.

    `corner_points` int (T, 3) point indices, `corner_positions` (T, 3, 3), `uvs` (T, 3, 2),
    `normals` (T, 3, 3) shading normals per corner or None (flat: the face normal)."""
    p = np.asarray(corner_positions, dtype=np.float64)
    uv = np.asarray(uvs, dtype=np.float64)[:, :, :2]
    tri = len(p)
    if tri == 0:
        return np.zeros((0, 3, 4), dtype=np.float32)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    sign = np.where(det < 0, -1.0, 1.0)
    # sign(det) (e1 dv2 - e2 dv1) = |det| dP/du; likewise for dP/dv.
    t_face = sign[:, None] * (e1 * d2[:, 1:2] - e2 * d1[:, 1:2])
    b_face = sign[:, None] * (e2 * d1[:, 0:1] - e1 * d2[:, 0:1])
    if normals is None:
        face_n = _normalise(np.cross(e1, e2))[0]
        n = np.repeat(face_n[:, None, :], 3, axis=1)
    else:
        n = _normalise(np.asarray(normals, dtype=np.float64))[0]
    # Vertices as MikkTSpace sees them: point, uv, normal and handedness all equal.
    vertex = _vertex_ids(np.asarray(corner_points).reshape(-1), uv.reshape(-1, 2),
                         n.reshape(-1, 3), np.repeat(sign, 3))
    count = int(vertex.max()) + 1
    t_corner = np.repeat(t_face, 3, axis=0)
    b_corner = np.repeat(b_face, 3, axis=0)
    t_acc = np.stack([np.bincount(vertex, t_corner[:, i], minlength=count) for i in range(3)], 1)
    b_acc = np.stack([np.bincount(vertex, b_corner[:, i], minlength=count) for i in range(3)], 1)
    nn = n.reshape(-1, 3)
    t = t_acc[vertex]
    b = b_acc[vertex]
    t = t - nn * np.einsum("ij,ij->i", t, nn)[:, None]  # Gram-Schmidt against N
    t, ok = _normalise(t)
    if not ok.all():
        t[~ok] = _any_perpendicular(nn[~ok])
    w = np.where(np.einsum("ij,ij->i", np.cross(nn, t), b) < 0, -1.0, 1.0)
    out = np.concatenate([t, w[:, None]], axis=1).reshape(tri, 3, 4)
    return out.astype(np.float32)
