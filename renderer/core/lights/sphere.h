// UsdLux SphereLight's sampling over a math policy (lights/light_sample.h): sphere.cpp
// runs it on one point, the path stream on its lanes. The bulb is sampled uniformly in
// the cone it subtends (pbrt-v4 style, with the small-angle series so distant bulbs keep
// their precision); treatAsPoint makes it a point light (a delta).
#pragma once

#include "lights/light_sample.h"

namespace tessera {

// sin^2 of the cone half-angle below which 1 - cos is replaced by its Taylor series.
constexpr float kSmallCone = 0.00068523f;

template <class M>
inline typename M::F sphere_one_minus_cos_max(typename M::F sin2_max) {
  using F = typename M::F;
  return M::select(sin2_max < kSmallCone, sin2_max / 2.0f, 1.0f - M::sqrt(M::max(F{}, 1.0f - sin2_max)));
}

// The bulb of `centre` and `radius`, a point light where `point`.
template <class M>
struct SphereOf {
  typename M::V centre;
  typename M::F radius;
  typename M::Mask point;
};

// A light sample of s, of radiance L (a point light's intensity), from p where `active`.
template <class M>
inline LightSampleOf<M> sample_sphere_light(const SphereOf<M> &s, typename M::V L, typename M::V p, typename M::F ux,
                                            typename M::F uy, typename M::Mask active) {
  using F = typename M::F;
  using V = typename M::V;
  using Mask = typename M::Mask;
  auto safe_sqrt = [](F x) { return M::sqrt(M::max(F{}, x)); };
  LightSampleOf<M> out;
  const V to_centre = s.centre - p;
  const F dc2 = M::dot(to_centre, to_centre);
  out.delta = s.point;
  // A point light: the direction to it, its intensity over the squared distance.
  const F dc = M::sqrt(dc2);
  out.wi = to_centre / dc;
  out.dist = dc;
  out.Li = L * (1.0f / dc2);
  out.pdf = F{} + 1.0f;
  out.ok = active & s.point & (dc2 != 0);
  const Mask bulb = M::and_not(active, s.point) & (dc2 > s.radius * s.radius);  // inside, nothing reaches p
  if (M::any(bulb)) {
    const F sin2_max = s.radius * s.radius / dc2;
    const F cos_max = safe_sqrt(1.0f - sin2_max);
    const F omc = sphere_one_minus_cos_max<M>(sin2_max);
    const auto small = sin2_max < kSmallCone;
    // cos theta uniform in [cos_max, 1]; sin^2 theta uniform in [0, sin2_max] for a small cone.
    const F cos_wide = (cos_max - 1.0f) * ux + 1.0f;
    const F sin2_t = M::select(small, sin2_max * ux, 1.0f - cos_wide * cos_wide);
    const F cos_t = M::select(small, M::sqrt(1.0f - sin2_t), cos_wide);
    // The angle at the centre between the axis and the sampled point of the surface.
    const F cos_alpha = sin2_t / M::sqrt(sin2_max) + cos_t * safe_sqrt(1.0f - sin2_t / sin2_max);
    const F sin_alpha = safe_sqrt(1.0f - cos_alpha * cos_alpha);
    F sin_phi, cos_phi;
    sincos_nonnegative<M>(uy * (2.0f * kPi), &sin_phi, &cos_phi);
    const typename M::Frame f = M::Frame::from_normal(normalized<M>(p - s.centre));
    const V w = f.to_world(V{sin_alpha * cos_phi, sin_alpha * sin_phi, cos_alpha});
    const V d = s.centre + w * s.radius - p;
    const F dist = M::sqrt(M::dot(d, d));
    out.wi = M::select(bulb, d / dist, out.wi);
    out.dist = M::select(bulb, dist, out.dist);
    out.Li = M::select(bulb, L, out.Li);
    out.pdf = M::select(bulb, 1.0f / ((2.0f * kPi) * omc), out.pdf);
    out.ok = M::select(bulb, dist != 0, out.ok);
  }
  return out;
}

// The density sample_sphere_light gives a direction from p that meets the bulb.
template <class M>
inline typename M::F sphere_light_pdf(const SphereOf<M> &s, typename M::V p) {
  using F = typename M::F;
  const typename M::V to_centre = s.centre - p;
  const F dc2 = M::dot(to_centre, to_centre), r2 = s.radius * s.radius;
  return M::select(dc2 <= r2, F{}, 1.0f / ((2.0f * kPi) * sphere_one_minus_cos_max<M>(r2 / dc2)));
}

}  // namespace tessera
