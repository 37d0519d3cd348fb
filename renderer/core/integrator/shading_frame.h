// The shading frame at a surface point with UsdPreviewSurface's (or OpenPBR's) `normal`
// input applied: one function for one path at a time (path_tracer.cpp) and the path
// stream's lanes (lane_materials.cpp), so both shade with the same bits.
#pragma once

#include "geometry/scene.h"
#include "math/vec.h"

namespace tessera {

// The frame about the mapped normal `tn` (tangent space): the tangent frame from
// SurfacePoint's dpdu and dpdv (the bitangent's side from dpdv, so mirrored uvs and
// tangents of handedness -1 flip it), the mapped normal kept on the geometric normal's side
// and bent where it would mirror `wo` (towards the viewer) into the surface. tn = (0, 0, 1)
// gives Frame::from_normal(sp.ns).
Frame shading_frame(const SurfacePoint &sp, Vec3 tn, Vec3 wo);

}  // namespace tessera
