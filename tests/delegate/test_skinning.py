"""UsdSkel skinning through the delegate: skinned points against hand-computed linear
blend skinning, placement by the Skeleton, and refits as the animation plays."""

import numpy as np
import pytest
from pxr import UsdSkel  # noqa: E402
from stagekit import new_stage, populate, world_points

from tessera.renderer._usd import Gf, Usd, UsdGeom


def _character(stage, weights=(1, 1, 1, 1), joints=(0, 0, 1, 1), per_point=1):
    """A two-joint arm (root at the origin, elbow at y = 1) skinning a 1 x 2 quad; the
    elbow turns 90 degrees about Z between frames 1 and 2. The SkelRoot sits at x = 10."""
    root = UsdSkel.Root.Define(stage, "/Char")
    UsdGeom.Xform(root.GetPrim()).AddTranslateOp().Set(Gf.Vec3d(10, 0, 0))
    skel = UsdSkel.Skeleton.Define(stage, "/Char/Skel")
    skel.CreateJointsAttr(["root", "root/elbow"])
    rest = [Gf.Matrix4d(1), Gf.Matrix4d().SetTranslate(Gf.Vec3d(0, 1, 0))]
    skel.CreateBindTransformsAttr(rest)
    skel.CreateRestTransformsAttr(rest)
    anim = UsdSkel.Animation.Define(stage, "/Char/Skel/Anim")
    anim.CreateJointsAttr(["root", "root/elbow"])
    anim.CreateTranslationsAttr().Set([Gf.Vec3f(0, 0, 0), Gf.Vec3f(0, 1, 0)], 1)
    anim.CreateScalesAttr().Set([Gf.Vec3h(1, 1, 1)] * 2, 1)
    anim.CreateRotationsAttr().Set([Gf.Quatf(1), Gf.Quatf(1)], 1)
    anim.GetRotationsAttr().Set([Gf.Quatf(1), Gf.Quatf(0.70710678, 0, 0, 0.70710678)], 2)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
        [anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Char/Arm")
    mesh.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 2, 0), (0, 2, 0)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr("none")
    mesh.AddTranslateOp().Set(Gf.Vec3d(100, 100, 100))  # ignored: the Skeleton places it
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, per_point).Set(list(joints))
    binding.CreateJointWeightsPrimvar(False, per_point).Set(list(weights))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1))
    return mesh


def test_skinned_points_follow_the_joints_and_the_skeleton_places_them():
    stage = new_stage()
    _character(stage)
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    assert np.allclose(world_points(sink, 0), [(10, 0, 0), (11, 0, 0), (11, 2, 0), (10, 2, 0)])
    stats = delegate.update(Usd.TimeCode(2))
    assert not stats.rebuilt and stats.meshes_refit == 1
    # The elbow (0, 1, 0) turned 90 degrees: (1, 2) -> (-1, 2), (0, 2) -> (-1, 1).
    assert np.allclose(world_points(sink, 0), [(10, 0, 0), (11, 0, 0), (9, 2, 0), (9, 1, 0)],
                       atol=1e-5)


def test_blended_weights_give_linear_blend_skinning():
    stage = new_stage()
    # Two influences per point: the top points are half root, half elbow.
    _character(stage, joints=(0, 1) * 4, weights=(1, 0, 1, 0, 0.5, 0.5, 0.5, 0.5), per_point=2)
    delegate, sink = populate(stage, time=Usd.TimeCode(2))
    p = world_points(sink, 0) - [10, 0, 0]
    # Half root (identity), half elbow (rotated): the average of both positions.
    assert np.allclose(p[2], 0.5 * np.array([1, 2, 0]) + 0.5 * np.array([-1, 2, 0]), atol=1e-5)
    assert np.allclose(p[3], 0.5 * np.array([0, 2, 0]) + 0.5 * np.array([-1, 1, 0]), atol=1e-5)


def test_blend_shapes_are_applied_with_the_animations_weights():
    stage = new_stage()
    mesh = _character(stage)
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Char/Skel/Anim"))
    anim.CreateBlendShapesAttr(["bulge"])
    anim.CreateBlendShapeWeightsAttr().Set([0.0], 1)
    anim.GetBlendShapeWeightsAttr().Set([0.5], 2)
    shape = UsdSkel.BlendShape.Define(stage, "/Char/Arm/bulge")
    shape.CreateOffsetsAttr([(0, 0, 2)])
    shape.CreatePointIndicesAttr([1])
    binding = UsdSkel.BindingAPI(mesh.GetPrim())
    binding.CreateBlendShapesAttr(["bulge"])
    binding.CreateBlendShapeTargetsRel().SetTargets([shape.GetPath()])
    delegate, sink = populate(stage, time=Usd.TimeCode(1))
    assert world_points(sink, 0)[1] == pytest.approx([11, 0, 0])
    delegate.update(Usd.TimeCode(2))
    # Half the offset (0, 0, 2) on point 1, which only the root joint moves (not at all).
    assert world_points(sink, 0)[1] == pytest.approx([11, 0, 1], abs=1e-5)
