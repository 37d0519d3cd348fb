"""UsdSkel: linear-blend skinning of meshes bound to a Skeleton under a SkelRoot.

The stage walk hands every SkelRoot to `SkelBindings.populate`; usd-core's UsdSkel.Cache
resolves which meshes are bound to which skeleton and animation. A skinned mesh's points
are then computed per frame by UsdSkelSkinningQuery.ComputeSkinnedPoints (the skinning
method the mesh asks for: classicLinear or dualQuaternion), in skeleton space; its world
transform is the Skeleton's, as UsdSkel specifies (the mesh's own transform does not
apply). An animated skeleton makes the mesh deform: the scene refits it each frame.

Not supported (warned): blend shapes (the mesh renders without them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from renderer._usd import Usd, UsdGeom

try:  # UsdSkel ships with usd-core; kept optional so a trimmed build still renders
    from pxr import UsdSkel
except ImportError:  # pragma: no cover
    UsdSkel = None


@dataclass
class SkinnedMesh:
    """How one mesh is skinned."""

    skinning: object  # UsdSkel.SkinningQuery
    skeleton: object  # UsdSkel.SkeletonQuery
    skel_prim: Usd.Prim

    def varies(self) -> bool:
        anim = self.skeleton.GetAnimQuery()
        return bool(anim and anim.JointTransformsMightBeTimeVarying())

    def skin(self, points, time: Usd.TimeCode) -> np.ndarray | None:
        """Skinned points (skeleton space) from the mesh's points at `time`, or None
        when UsdSkel cannot skin them (then the mesh renders undeformed)."""
        transforms = self.skeleton.ComputeSkinningTransforms(time)
        if transforms is None or points is None:
            return None
        skinned = type(points)(points)  # ComputeSkinnedPoints works in place
        if not self.skinning.ComputeSkinnedPoints(transforms, skinned, time):
            return None
        return np.asarray(skinned, dtype=np.float32).reshape(-1, 3)

    def warnings(self) -> list[str]:
        if self.skinning.HasBlendShapes():
            return ["UsdSkel blend shapes are not supported; the mesh renders without them"]
        return []


class SkelBindings:
    """The skinned meshes of a stage, found SkelRoot by SkelRoot."""

    def __init__(self) -> None:
        self.cache = UsdSkel.Cache() if UsdSkel is not None else None
        self.targets: dict[str, SkinnedMesh] = {}

    def populate(self, root: Usd.Prim) -> list[str]:
        """Resolve the bindings under a SkelRoot; returns problems as messages."""
        if self.cache is None:
            return ["UsdSkel is not available in this usd-core; skinning ignored"]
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
    return UsdSkel is not None and prim.IsA(UsdSkel.Root)
