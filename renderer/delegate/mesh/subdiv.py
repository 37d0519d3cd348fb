"""Uniform Catmull-Clark refinement of polygon meshes, for `subdivisionScheme =
catmullClark` meshes that ask for it (docs/usd-support.md, "Subdivision").

One level turns every n-gon into n quads: a point per vertex, per edge and per face
(Catmull and Clark 1978). Interior rules are the classic ones; boundaries follow USD's
default `interpolateBoundary = edgeAndCorner`: boundary edges refine as cubic B-spline
curves, and a boundary vertex with a single face (a corner) stays put. Non-manifold
edges (more than two faces) are treated as boundaries. Creases and corners authored with
`creaseIndices` / `cornerIndices` are not applied.

Primvars go along: `vertex` ones with the same stencils as the points, `varying` and
`faceVarying` ones bilinearly, `uniform` ones by the parent face. The result is the
refined control mesh (not the limit surface); its normals are computed smooth by the
mesh adapter, as USD specifies for subdivision surfaces (authored normals are ignored).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_LEVEL = 4  # every level multiplies the face count by about 4


def _scatter(index: np.ndarray, values: np.ndarray, rows: int) -> np.ndarray:
    """out[i] = sum of values[k] where index[k] == i, for (K, C) values."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    out = np.empty((rows, values.shape[1]))
    for c in range(values.shape[1]):
        out[:, c] = np.bincount(index, weights=values[:, c], minlength=rows)
    return out


@dataclass
class CatmullClarkLevel:
    """One refinement step of a fixed topology: apply it to points and primvars."""

    point_count: int
    counts: np.ndarray
    indices: np.ndarray
    # derived topology
    fv_face: np.ndarray
    fv_next: np.ndarray  # face-vertex index of the next corner in the face
    fv_prev: np.ndarray
    fv_edge: np.ndarray  # edge id of the edge from this corner to the next
    edge_a: np.ndarray
    edge_b: np.ndarray
    edge_faces: np.ndarray  # faces per edge
    # the refined topology
    child_counts: np.ndarray
    child_indices: np.ndarray
    child_parent: np.ndarray  # parent face of each child face

    @classmethod
    def build(cls, counts: np.ndarray, indices: np.ndarray, point_count: int) -> CatmullClarkLevel:
        counts = np.asarray(counts, dtype=np.int64)
        indices = np.asarray(indices, dtype=np.int64)
        faces = len(counts)
        starts = np.concatenate(([0], np.cumsum(counts)[:-1])) if faces else counts
        fv_face = np.repeat(np.arange(faces), counts)
        local = np.arange(len(indices)) - starts[fv_face]
        n = counts[fv_face]
        fv_next = starts[fv_face] + (local + 1) % n
        fv_prev = starts[fv_face] + (local - 1) % n
        a, b = indices, indices[fv_next]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keys = lo * point_count + hi
        unique, fv_edge = np.unique(keys, return_inverse=True)
        edge_a, edge_b = unique // point_count, unique % point_count
        edge_faces = np.bincount(fv_edge, minlength=len(unique))
        # Child points: vertex points [0, P), edge points [P, P + E), face points after.
        vp = indices
        ep = point_count + fv_edge
        fp = point_count + len(unique) + fv_face
        ep_prev = point_count + fv_edge[fv_prev]
        child_indices = np.stack([vp, ep, fp, ep_prev], axis=1).reshape(-1)
        return cls(point_count, counts, indices, fv_face, fv_next, fv_prev, fv_edge, edge_a,
                   edge_b, edge_faces, np.full(len(indices), 4, dtype=np.int64),
                   child_indices, fv_face.copy())

    @property
    def child_point_count(self) -> int:
        return self.point_count + len(self.edge_a) + len(self.counts)

    def _face_average(self, fv_values: np.ndarray) -> np.ndarray:
        return _scatter(self.fv_face, fv_values, len(self.counts)) / self.counts[:, None]

    def refine_vertex(self, values: np.ndarray) -> np.ndarray:
        """Catmull-Clark stencils for points and `vertex` primvars: (P, C) -> (P', C)."""
        v = np.asarray(values, dtype=np.float64).reshape(self.point_count, -1)
        P, E = self.point_count, len(self.edge_a)
        face_pts = self._face_average(v[self.indices])
        # Edge points: interior (v0 + v1 + f0 + f1) / 4; boundary the midpoint.
        face_sum = _scatter(self.fv_edge, face_pts[self.fv_face], E)
        ends = v[self.edge_a] + v[self.edge_b]
        interior = self.edge_faces == 2
        edge_pts = np.where(interior[:, None], (ends + face_sum) / 4.0, ends / 2.0)
        # Vertex points.
        both = np.concatenate([self.edge_a, self.edge_b])
        valence = np.bincount(both, minlength=P)
        faces_at = np.bincount(self.indices, minlength=P)
        q = _scatter(self.indices, face_pts[self.fv_face], P)
        q /= np.maximum(faces_at, 1)[:, None]
        mid = ends / 2.0
        r = _scatter(both, np.concatenate([mid, mid]), P) / np.maximum(valence, 1)[:, None]
        nval = valence[:, None].astype(np.float64)
        smooth = (q + 2.0 * r + (nval - 3.0) * v) / np.maximum(nval, 1.0)
        boundary_edge = ~interior
        b_count = np.bincount(np.concatenate([self.edge_a[boundary_edge],
                                              self.edge_b[boundary_edge]]), minlength=P)
        b_neighbours = _scatter(
            np.concatenate([self.edge_a[boundary_edge], self.edge_b[boundary_edge]]),
            np.concatenate([v[self.edge_b[boundary_edge]], v[self.edge_a[boundary_edge]]]), P)
        crease = (6.0 * v + b_neighbours) / 8.0
        vertex_pts = np.where((b_count == 2)[:, None], crease, smooth)
        # Corners (one face) and non-manifold boundary vertices stay where they are;
        # isolated points (no face) too.
        keep = (b_count > 2) | ((b_count == 2) & (faces_at == 1)) | (faces_at == 0)
        vertex_pts[keep] = v[keep]
        return np.concatenate([vertex_pts, edge_pts, face_pts])

    def refine_varying(self, values: np.ndarray) -> np.ndarray:
        """Bilinear refinement of `varying` primvars (per point)."""
        v = np.asarray(values, dtype=np.float64).reshape(self.point_count, -1)
        face_pts = self._face_average(v[self.indices])
        edge_pts = (v[self.edge_a] + v[self.edge_b]) / 2.0
        return np.concatenate([v, edge_pts, face_pts])

    def refine_face_varying(self, values: np.ndarray) -> np.ndarray:
        """Bilinear refinement of `faceVarying` primvars: a value per child face-vertex."""
        v = np.asarray(values, dtype=np.float64).reshape(len(self.indices), -1)
        face = self._face_average(v)[self.fv_face]
        nxt = (v + v[self.fv_next]) / 2.0
        prv = (v + v[self.fv_prev]) / 2.0
        return np.stack([v, nxt, face, prv], axis=1).reshape(-1, v.shape[1])


@dataclass
class Refinement:
    """Several levels of one topology, and the original face of each final face."""

    levels: list[CatmullClarkLevel]
    counts: np.ndarray
    indices: np.ndarray
    point_count: int
    base_face: np.ndarray
    face_keep: np.ndarray  # original faces that were refined (3 or more vertices)
    fv_keep: np.ndarray  # their face-vertices

    def points(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        for level in self.levels:
            p = level.refine_vertex(p)
        return p.astype(np.float32)

    def primvar(self, values: np.ndarray, interpolation: str) -> np.ndarray:
        """A flattened primvar on the refined topology (same interpolation token)."""
        v = np.asarray(values)
        if interpolation == "faceVarying" and len(v) == len(self.fv_keep):
            v = v[self.fv_keep]
        elif interpolation == "uniform" and len(v) == len(self.face_keep):
            v = v[self.face_keep]
        width = v.shape[1] if v.ndim > 1 else 1
        out = v.astype(np.float64).reshape(len(v), width)
        for level in self.levels:
            if interpolation == "vertex":
                out = level.refine_vertex(out)
            elif interpolation == "varying":
                out = level.refine_varying(out)
            elif interpolation == "faceVarying":
                out = level.refine_face_varying(out)
            elif interpolation == "uniform":
                out = out[level.child_parent]
        return out.astype(np.float32).reshape((len(out), width) if v.ndim > 1 else (len(out),))


def refine(counts: np.ndarray, indices: np.ndarray, point_count: int, level: int) -> Refinement:
    """`level` uniform Catmull-Clark levels of a topology (faces with fewer than three
    vertices are dropped first)."""
    level = max(0, min(int(level), MAX_LEVEL))
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    keep = counts >= 3
    base_face = np.flatnonzero(keep)
    fv_keep = np.repeat(keep, counts)
    if not keep.all():
        counts, indices = counts[keep], indices[fv_keep]
    levels = []
    points = point_count
    for _ in range(level):
        step = CatmullClarkLevel.build(counts, indices, points)
        levels.append(step)
        base_face = base_face[step.child_parent]
        counts, indices, points = step.child_counts, step.child_indices, step.child_point_count
    return Refinement(levels, counts, indices, points, base_face, keep, fv_keep)
