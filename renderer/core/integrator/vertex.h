// The arithmetic of a path vertex that one path at a time (path_tracer.cpp) and the path
// stream's lanes (path_stream.cpp) share, written once over a math policy
// (math/math_policy.h): the stream computes its lanes' vertices with the same code, so the
// same bits (tests/core/test_path_stream.py).
#pragma once

#include "math/math_policy.h"
#include "sampling/warp.h"

namespace tessera {

// Origin nudged off the surface along the geometric normal, towards the side of `dir`.
template <class M>
inline typename M::V offset_origin(typename M::V p, typename M::V ng, typename M::V dir) {
  using F = typename M::F;
  const F m = M::max(M::abs(p.x), M::max(M::abs(p.y), M::abs(p.z)));
  const F eps = 1e-5f * (1.0f + m);
  return p + ng * M::select(M::dot(dir, ng) > 0, eps, -eps);
}

// Russian roulette on the path throughput `beta`, from `u`: returns where the path ends;
// elsewhere beta and beta_before are reweighted (unbiased). The survival probability is
// the square root of the throughput's largest channel, as in Cycles: display transforms
// compress radiance roughly like a square root, so paths whose throughput has fallen to
// 0.25 still matter about half as much, not a quarter. Measured on the Cornell box: 22%
// less error for 8% more time per sample than survival = throughput.
template <class M>
inline typename M::Mask ends_by_roulette(typename M::F u, typename M::V *beta, typename M::V *beta_before) {
  using F = typename M::F;
  const F q = M::max(F{}, 1.0f - M::sqrt(M::max(F{}, M::max_component(*beta))));
  *beta = *beta / (1.0f - q);
  *beta_before = *beta_before / (1.0f - q);
  return u < q;
}

// Next-event estimation: what a light sample adds, radiance Li from a light chosen with
// probability pmf and sampled with solid-angle density pdf, through a BSDF whose f |cos|
// toward it is f (the light's diffuse and specular multipliers applied) and whose
// density for it is bsdf_pdf. Multiple importance sampling (the power heuristic) weighs
// it against BSDF sampling, unless the light is a delta one that BSDF sampling cannot
// hit. `transmittance` is what volumes let through along the shadow ray.
template <class M>
inline typename M::V light_sample_contribution(typename M::V beta, typename M::V f, typename M::V Li,
                                               typename M::V transmittance, typename M::F pmf, typename M::F pdf,
                                               typename M::Mask delta, typename M::F bsdf_pdf) {
  using F = typename M::F;
  const F w = M::select(delta, F{} + 1.0f, power_heuristic<M>(pmf * pdf, bsdf_pdf));
  return beta * f * Li * transmittance * (w / (pmf * pdf));
}

// The far end of a shadow ray from o toward a light sample `dist` along wi from p (o is
// p offset off the surface): just short of the light, so the light does not shadow itself.
template <class M>
inline typename M::F shadow_ray_tmax(typename M::V p, typename M::V wi, typename M::F dist, typename M::V o) {
  using F = typename M::F;
  const typename M::V to_light = p + wi * dist - o;
  return M::select(M::abs(dist) == kInf, F{} + kInf, M::sqrt(M::dot(to_light, to_light)) * (1 - 1e-4f));
}

// An indirect contribution v with its largest channel limited to `limit`
// (IntegratorSettings::clamp_indirect), where `indirect`.
template <class M>
inline typename M::V limit_indirect(typename M::V v, typename M::Mask indirect, float limit) {
  const typename M::F largest = M::max_component(v);
  return M::select(indirect & (largest > limit), v * (limit / largest), v);
}

// Ray cones (Akenine-Moller et al., "Texture Level of Detail Strategies for Real-Time Ray
// Tracing", Ray Tracing Gems, 2019, ch. 20): a path carries its cone's width at the ray's
// origin and its spread angle. The width where the ray hits, `t` along it:
template <class M>
inline typename M::F cone_width_at(typename M::F width, typename M::F spread, typename M::F t) {
  return width + spread * t;
}

// A bounce's widening of the cone, the rule by lobe width: a direction drawn with density
// `pdf` (solid angle) stands for a cone of solid angle 1 / pdf, whose angle is about
// sqrt(1 / pdf), at most kMaxBounceSpread (so a Lambert bounce, pdf <= 1/pi, adds the cap and a
// glossy GGX lobe of alpha a about a). Delta lobes (mirrors, smooth glass) keep the spread;
// the surface's curvature is not taken into account.
constexpr float kMaxBounceSpread = 0.25f;
template <class M>
inline typename M::F cone_spread_after_bounce(typename M::F spread, typename M::F pdf, typename M::Mask delta) {
  using F = typename M::F;
  const F widen = M::min(F{} + kMaxBounceSpread, 1.0f / M::sqrt(M::max(pdf, F{} + 1e-12f)));
  return M::select(delta, spread, spread + widen);
}

}  // namespace tessera
