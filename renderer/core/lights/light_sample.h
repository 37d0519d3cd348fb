// A light sample over a math policy (math/math_policy.h): each light kind that the path
// stream samples in its lanes writes its sampler once as a template on this (rect.h,
// sphere.h, disk.h, distant.h), which its .cpp runs on one point (ScalarMath) and the
// stream on its lanes (lanes::LaneMath): the same operations, so the same bits. Also the
// area-measure sample and density every flat light shares.
#pragma once

#include "lights/light.h"
#include "math/math_policy.h"
#include "math/polynomial_trig.h"

namespace tessera {

template <class M>
struct LightSampleOf {
  typename M::V Li;  // incident radiance (irradiance-equivalent for delta lights)
  typename M::V wi;  // unit direction towards the light
  typename M::F dist{}, pdf{};  // dist: infinity for distant lights; pdf: solid angle (1 for delta)
  typename M::Mask ok{}, delta{};  // ok: a sample was found (its other fields stand)
};

// The one-point sample as the scalar light interface (light.h) returns it; false when
// no sample was found.
inline bool to_light_sample(const LightSampleOf<ScalarMath> &s, LightSample *out) {
  out->wi = s.wi;
  out->dist = s.dist;
  out->Li = s.Li;
  out->pdf = s.pdf;
  out->delta = s.delta;
  return s.ok;
}

template <class M>
inline typename M::V normalized(typename M::V v) {
  return v / M::sqrt(M::dot(v, v));
}

// The solid-angle density at p of a point drawn uniformly on a flat light of `area`,
// reached at distance `dist` where the light's cosine is cos_light (0 where it does
// not face p).
template <class M>
inline typename M::F area_pdf_to_solid_angle(typename M::F area, typename M::F dist, typename M::F cos_light) {
  using F = typename M::F;
  return M::select((area <= 0) | (cos_light <= 0), F{}, dist * dist / (cos_light * area));
}

// The cosine at a flat light of normal n of the direction wi reaching it from p: one
// side emits, both when two_sided.
template <class M>
inline typename M::F flat_light_cosine(typename M::V n, typename M::V wi, typename M::Mask two_sided) {
  const typename M::F c = M::dot(n, wi);
  return M::select(two_sided, M::abs(c), -c);
}

// A light sample from p of the point q drawn uniformly on a light's area, with surface
// normal n there, where `active`.
template <class M>
inline LightSampleOf<M> area_sample(typename M::V p, typename M::V q, typename M::V n, typename M::Mask two_sided,
                                    typename M::F area, typename M::V L, typename M::Mask active) {
  LightSampleOf<M> s;
  const typename M::V to = q - p;
  s.dist = M::sqrt(M::dot(to, to));
  s.wi = to / s.dist;
  const typename M::F cos_l = flat_light_cosine<M>(n, s.wi, two_sided);
  s.pdf = area_pdf_to_solid_angle<M>(area, s.dist, cos_l);
  s.Li = L;
  s.ok = active & (s.dist > 0) & (cos_l > 0) & (s.pdf > 0);
  s.delta = typename M::Mask{};
  return s;
}

}  // namespace tessera
