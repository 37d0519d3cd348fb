"""UsdSkel: linear-blend skinning of meshes bound to a Skeleton under a SkelRoot.

The stage walk hands every SkelRoot to `SkelBindings.populate`; usd-core's UsdSkel.Cache
resolves which meshes are bound to which skeleton and animation. A skinned mesh's points
are then computed per frame by UsdSkelSkinningQuery.ComputeSkinnedPoints (the skinning
method the mesh asks for: classicLinear or dualQuaternion), in skeleton space; its world
transform is the Skeleton's, as UsdSkel specifies (the mesh's own transform does not
apply). Blend shapes (with in-betweens) are applied first, with the weights of the
skeleton's animation, as UsdSkel orders them. An animated skeleton or animated blend
shape weights make the mesh deform: the scene refits it each frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tessera.renderer._usd import Usd, UsdGeom, UsdSkel


@dataclass
class SkinnedMesh:
    """How one mesh is skinned."""

    skinning: object  # UsdSkel.SkinningQuery
    skeleton: object  # UsdSkel.SkeletonQuery
    skel_prim: Usd.Prim

    def varies(self) -> bool:
        anim = self.skeleton.GetAnimQuery()
        if not anim:
            return False
        if anim.JointTransformsMightBeTimeVarying():
            return True
        return bool(self.skinning.HasBlendShapes() and anim.BlendShapeWeightsMightBeTimeVarying())

    def _apply_blend_shapes(self, points, time: Usd.TimeCode) -> None:
        """Add the weighted blend shape offsets to `points` (a VtArray, in place)."""
        anim = self.skeleton.GetAnimQuery()
        if not anim or not self.skinning.HasBlendShapes():
            return
        weights = anim.ComputeBlendShapeWeights(time)
        if weights is None:
            return
        mapper = self.skinning.GetBlendShapeMapper()
        if mapper and not mapper.IsNull():
            weights = mapper.Remap(weights)
        query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(self.skinning.GetPrim()))
        sub_weights, shape_indices, sub_indices = query.ComputeSubShapeWeights(weights)
        query.ComputeDeformedPoints(sub_weights, shape_indices, sub_indices,
                                    query.ComputeBlendShapePointIndices(),
                                    query.ComputeSubShapePointOffsets(), points)

    def skin(self, points, time: Usd.TimeCode) -> np.ndarray | None:
        """Deformed points (skeleton space) from the mesh's points at `time`: blend
        shapes, then skinning. None when UsdSkel cannot skin them (then the mesh renders
        undeformed)."""
        transforms = self.skeleton.ComputeSkinningTransforms(time)
        if transforms is None or points is None:
            return None
        deformed = type(points)(points)  # UsdSkel deforms in place
        self._apply_blend_shapes(deformed, time)
        if not self.skinning.ComputeSkinnedPoints(transforms, deformed, time):
            return None
        return np.asarray(deformed, dtype=np.float32).reshape(-1, 3)

    def warnings(self) -> list[str]:
        return []


class SkelBindings:
    """The skinned meshes of a stage, found SkelRoot by SkelRoot."""

    def __init__(self) -> None:
        self.cache = UsdSkel.Cache()
        self.targets: dict[str, SkinnedMesh] = {}

    def populate(self, root: Usd.Prim) -> list[str]:
        """Resolve the bindings under a SkelRoot; returns problems as messages."""
        skel_root = UsdSkel.Root(root)
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        self.cache.Populate(skel_root, predicate)
        for binding in self.cache.ComputeSkelBindings(skel_root, predicate):
            skeleton = binding.GetSkeleton()
            query = self.cache.GetSkelQuery(skeleton)
            if not query:
                continue
            for target in binding.GetSkinningTargets():
                prim = target.GetPrim()
                if prim.IsA(UsdGeom.Mesh):
                    self.targets[str(prim.GetPath())] = SkinnedMesh(target, query,
                                                                    skeleton.GetPrim())
        return []

    def get(self, prim: Usd.Prim) -> SkinnedMesh | None:
        return self.targets.get(str(prim.GetPath())) if self.targets else None


def is_skel_root(prim: Usd.Prim) -> bool:
    return prim.IsA(UsdSkel.Root)
