"""The core's ray hits agree with embreex's (an independent Embree wrapper) on the same
triangles, including through instance transforms."""

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from tessera.renderer import _core as core

from . import scenes


def _random_soup(rng, n):
    centres = rng.uniform(-3, 3, (n, 1, 3))
    return (centres + rng.normal(scale=0.4, size=(n, 3, 3))).astype(np.float32)


def _rays(rng, n):
    origins = rng.uniform(-6, 6, (n, 3)).astype(np.float32)
    targets = rng.uniform(-2, 2, (n, 3)).astype(np.float32)
    d = targets - origins
    return origins, (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def _oracle(triangles_world, origins, directions):
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, triangles_world)
    res = scene.run(origins, directions, output=1)
    t = np.where(res["geomID"] >= 0, res["tfar"], np.inf)
    return t, res["primID"]


def test_hits_match_embreex_on_a_triangle_soup():
    rng = np.random.default_rng(42)
    tris = _random_soup(rng, 3000)
    scene = core.Scene()
    m = scene.add_material(core.PreviewSurface())
    points = tris.reshape(-1, 3)
    index = np.arange(points.shape[0], dtype=np.uint32).reshape(-1, 3)
    scenes.add_mesh(scene, np.ascontiguousarray(points), index, m)
    scene.commit()
    origins, directions = _rays(rng, 20000)
    t, inst, tri = scene.intersect(origins, directions)
    t_ref, prim_ref = _oracle(tris, origins, directions)
    both = np.isfinite(t) & np.isfinite(t_ref)
    # Hit/miss agreement (rays grazing an edge may legitimately differ in one or two cases).
    assert (np.isfinite(t) != np.isfinite(t_ref)).sum() <= 2
    assert both.sum() > 5000
    np.testing.assert_allclose(t[both], t_ref[both], rtol=1e-4, atol=1e-4)
    assert (tri[both] == prim_ref[both]).mean() > 0.999


def test_instanced_hits_match_embreex_on_transformed_triangles():
    rng = np.random.default_rng(7)
    tris = _random_soup(rng, 500)
    points = np.ascontiguousarray(tris.reshape(-1, 3))
    index = np.arange(points.shape[0], dtype=np.uint32).reshape(-1, 3)
    scene = core.Scene()
    m = scene.add_material(core.PreviewSurface())
    mesh = scene.add_mesh(points, index, np.zeros(len(index), np.uint32))
    xforms = [scenes.translate(8, 0, 0),
              np.diag([1.5, 0.5, 2.0, 1.0]) @ scenes.rotate_x(30) @ scenes.translate(-8, 1, 0),
              np.diag([-1.0, 1.0, 1.0, 1.0]) @ scenes.translate(0, 0, 9)]
    world = []
    for x in xforms:
        scene.add_instance(mesh, x)
        homog = np.concatenate([points, np.ones((len(points), 1), np.float32)], axis=1)
        world.append((homog @ x)[:, :3].reshape(-1, 3, 3))
    scene.commit()
    del m
    origins = rng.uniform(-14, 14, (20000, 3)).astype(np.float32)
    targets = rng.uniform(-9, 9, (20000, 3)).astype(np.float32)
    d = targets - origins
    directions = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    t, inst, tri = scene.intersect(origins, directions)
    t_ref, prim_ref = _oracle(np.concatenate(world).astype(np.float32), origins, directions)
    both = np.isfinite(t) & np.isfinite(t_ref)
    assert (np.isfinite(t) != np.isfinite(t_ref)).sum() <= 3
    assert both.sum() > 1000
    np.testing.assert_allclose(t[both], t_ref[both], rtol=1e-4, atol=1e-4)
    global_prim = inst[both] * len(index) + tri[both]
    assert (global_prim == prim_ref[both]).mean() > 0.999
