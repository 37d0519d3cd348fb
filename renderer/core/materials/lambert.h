// The Lambert lobe, f = albedo / pi, over a math policy (math/math_policy.h): what
// PreviewSurfaceBsdf computes for a plain Lambertian (is_plain_lambert) and what the path
// stream computes for its lanes' Lambert vertices.
#pragma once

#include "materials/lobe.h"
#include "sampling/warp.h"

namespace tessera {

// f |cos theta_i| toward wi (world space), and in *pdf the density of lambert_sample
// choosing wi. The lobe is two-sided: it reflects on wo's side of the shading normal.
template <class M>
inline BsdfValueOf<M> lambert_eval(const ShadingFrame<M> &sp, typename M::V albedo, typename M::V wi,
                                   typename M::F *pdf) {
  using F = typename M::F;
  using V = typename M::V;
  // The cosine alone, not the whole local direction.
  const F cos_i = M::dot(wi, sp.frame.n);
  const auto lit = sp.wo_z * cos_i > 0;
  *pdf = M::select(lit, M::abs(cos_i) * kInvPi, F{});
  // Shading normals must not let light through the geometric surface: the geometric and
  // shading sides of wi must agree.
  const auto geo_reflect = M::dot(wi, sp.ng) * sp.wo_dot_ng > 0;
  return {M::select(lit & geo_reflect, albedo * (kInvPi * M::abs(cos_i)), V{}), V{}};
}

// A direction cosine-distributed on wo's side: exact for a Lambertian, f |cos| / pdf is
// the albedo. Returns where a direction was found (not where wo or the sample lies in
// the tangent plane).
template <class M>
inline typename M::Mask lambert_sample(const ShadingFrame<M> &sp, typename M::V albedo, typename M::F ux,
                                       typename M::F uy, BsdfSampleOf<M> *out) {
  using F = typename M::F;
  using V = typename M::V;
  V wi = sample_cosine_hemisphere<M>(ux, uy);
  wi.z = wi.z * M::select(sp.wo_z < 0, F{} - 1.0f, F{} + 1.0f);
  out->wi = sp.frame.to_world(wi);
  // A shading normal must not send the path through the geometric surface.
  const auto geo_reflect = M::dot(out->wi, sp.ng) * sp.wo_dot_ng > 0;
  out->weight_diffuse = M::select(geo_reflect, albedo, V{});
  out->weight_specular = V{};
  out->pdf = M::abs(wi.z) * kInvPi;
  out->delta = typename M::Mask{};
  return (sp.wo_z != 0) & (wi.z != 0);
}

}  // namespace tessera
