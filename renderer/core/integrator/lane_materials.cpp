#include "integrator/lane_materials.h"

#include <algorithm>

#include "integrator/shading_frame.h"

namespace tessera {

namespace {

// A material's inputs are the lanes' BSDF's: plain Lambert or an opaque base, no emission.
bool lane_bsdf(const PreviewSurface &m) { return (is_plain_lambert(m) || is_opaque_base(m)) && !m.is_emissive(); }

bool flat_normal(const PreviewSurface &m) { return m.normal.x == 0 && m.normal.y == 0 && m.normal.z == 1; }

}  // namespace

LaneSurface lane_surface(const PreviewSurface &m) {
  LaneSurface s;
  s.diffuse_color = m.diffuse_color;
  s.specular_color = m.specular_color;
  s.metallic = clamp01(m.metallic);
  s.ior = std::max(1.0f + 1e-4f, m.ior);
  s.alpha = roughness_to_alpha(m.roughness);
  s.use_vertex_color = m.use_vertex_color;
  s.specular_workflow = m.use_specular_workflow;
  s.glossy = !is_plain_lambert(m);
  return s;
}

bool lane_material(const PreviewSurface &m, const ShadingProgram *program) {
  if (!program) return lane_bsdf(m);
  if (program->kind() != MaterialKind::preview_surface || program->binds_emission()) return false;
  if (program->binds(ShadingInput::clearcoat)) return false;
  // A bound opacity without a cut-out is (partly) transmissive: the lanes would only
  // hand its hits on.
  if (program->binds(ShadingInput::opacity) && !program->has_cutout(m)) return false;
  // Bound roughness and metallic may leave a lane's texel outside the lanes' BSDF
  // (shade_lane sees it); the constant inputs must not already.
  return lane_bsdf(m) || (program->binds(ShadingInput::roughness) && clamp01(m.clearcoat) == 0 && !m.is_emissive());
}

bool lane_material_shades(const PreviewSurface &m, const ShadingProgram *program) {
  return program || !flat_normal(m);
}

bool shade_lane(const Scene &scene, const Hit &hit, const SurfacePoint &sp, Vec3 dir, float cone_width,
                bool anisotropic, LaneShading *out) {
  const PreviewSurface m = shade(scene, hit, sp, dir, cone_width, anisotropic);
  if (!lane_bsdf(m)) return false;
  out->surface = lane_surface(m);
  out->base_color = m.use_vertex_color ? sp.vertex_color : m.diffuse_color;
  out->normal = shading_frame(sp, m.normal, -dir).n;
  return true;
}

}  // namespace tessera
