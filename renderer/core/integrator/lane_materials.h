// The materials whose surface vertices the path stream's lanes compute together
// (path_stream.cpp's lane_vertex): plain Lambert or an opaque base (a rough GGX lobe over
// a diffuse one, no coat: materials/opaque_base.h), not emissive, with or without a
// shading program and a `normal` input. A shading program runs on each lane's hit
// (scalar, lane by lane: the same ShadingProgram::shade one path at a time runs), giving
// the inputs the lanes' BSDF reads; a lane whose shaded inputs fall outside the lanes'
// BSDF (a texel of roughness 0, opacity below 1 without a cut-out) takes advance_path().
#pragma once

#include "geometry/scene.h"
#include "materials/preview_surface.h"
#include "math/vec.h"
#include "shading/program.h"

namespace tessera {

// A lane material's inputs as the lanes read them (PreviewSurfaceBsdf's, from the same
// expressions): glossy is false for a plain Lambertian.
struct LaneSurface {
  Vec3 diffuse_color, specular_color;
  float metallic = 0, ior = 1.5f, alpha = 1;
  bool use_vertex_color = false, specular_workflow = false, glossy = false;
};
LaneSurface lane_surface(const PreviewSurface &m);

// Whether the vertices of a UsdPreviewSurface material (its constant inputs `m`, its
// program or null) may be lane work. With a program: none of its bound inputs feeds the
// emission or the coat, and a bound opacity is a cut-out's (the program can still make a
// lane's inputs fall outside the lanes' BSDF: shade_lane says so per hit).
bool lane_material(const PreviewSurface &m, const ShadingProgram *program);

// Whether a lane material's hits need shade_lane (a program, or a constant `normal`):
// the others read their LaneSurface as it is.
bool lane_material_shades(const PreviewSurface &m, const ShadingProgram *program);

// One lane's shaded inputs: what shade_hit() in path_tracer.cpp gives PreviewSurfaceBsdf.
struct LaneShading {
  LaneSurface surface;
  Vec3 base_color;  // before clamping, displayColor substituted
  Vec3 normal;      // the shading frame's normal, the `normal` input applied
};

// The hit's material (sp.material, a lane material) shaded over the footprint of a ray
// cone `cone_width` wide arriving along `dir`, as one path at a time shades it. False
// where the shaded inputs are not lane work (the lane takes advance_path()).
bool shade_lane(const Scene &scene, const Hit &hit, const SurfacePoint &sp, Vec3 dir, float cone_width,
                bool anisotropic, LaneShading *out);

}  // namespace tessera
