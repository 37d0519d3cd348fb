// UsdLux DomeLight's sampling, density and radiance over a math policy
// (lights/light_sample.h): dome.cpp runs them on one direction, the path stream on its
// lanes (light sampling, and rays that leave the scene). A constant dome is sampled
// uniformly over the sphere; a textured one from its lat-long map's 2-D distribution
// (lights/latlong.h), whose CDF searches and texel reads gather per lane.
#pragma once

#include "lights/light_sample.h"
#include "lights/latlong.h"
#include "sampling/warp.h"

namespace tessera {

// A dome light: its X Y Z axes in the world, its radiance (the map's multiplier), its
// map or null. The map is one for every lane (the lanes loop over the domes they chose).
template <class M>
struct DomeOf {
  typename M::V u, v, n;
  typename M::V L;
  const LightTexture *texture;
};

// d (world) in the dome's frame.
template <class M>
inline typename M::V to_dome(const DomeOf<M> &dome, typename M::V d) {
  return {M::dot(d, dome.u), M::dot(d, dome.v), M::dot(d, dome.n)};
}

// d(solid angle) = sin(theta) dtheta dphi = 2 pi^2 sin(theta) ds dt.
constexpr float kLatlongJacobian = 2 * kPi * kPi;

template <class M>
inline LightSampleOf<M> sample_dome_light(const DomeOf<M> &dome, typename M::F ux, typename M::F uy,
                                          typename M::Mask active) {
  using F = typename M::F;
  LightSampleOf<M> out;
  out.dist = F{} + kInf;
  out.delta = typename M::Mask{};
  if (!dome.texture) {
    out.wi = sample_uniform_sphere<M>(ux, uy);
    out.Li = dome.L;
    out.pdf = F{} + kUniformSpherePdf;
    out.ok = active;
    return out;
  }
  F s, t, pdf_st, sin_theta;
  sample_distribution<M>(dome.texture->latlong_distribution(), ux, uy, active, &s, &t, &pdf_st);
  const typename M::V d = latlong_direction<M>(s, t, &sin_theta);
  out.ok = active & (sin_theta > 0.0f) & (pdf_st > 0.0f);
  out.wi = normalized<M>(dome.u * d.x + dome.v * d.y + dome.n * d.z);
  out.Li = dome.L * latlong_lookup<M>(*dome.texture, s, t, active);
  out.pdf = pdf_st / (kLatlongJacobian * sin_theta);
  return out;
}

// The density sample_dome_light gives the direction wi.
template <class M>
inline typename M::F dome_light_pdf(const DomeOf<M> &dome, typename M::V wi, typename M::Mask active) {
  using F = typename M::F;
  if (!dome.texture) return F{} + kUniformSpherePdf;
  const typename M::V d = to_dome<M>(dome, wi);
  const F sin_theta = M::sqrt(d.x * d.x + d.z * d.z);
  F s, t;
  latlong_coordinates<M>(d, &s, &t);
  const F pdf = distribution_pdf<M>(dome.texture->latlong_distribution(), s, t, active);
  return M::select(sin_theta > 0.0f, pdf / (kLatlongJacobian * sin_theta), F{});
}

// The radiance arriving along -wi (from direction wi).
template <class M>
inline typename M::V dome_light_radiance(const DomeOf<M> &dome, typename M::V wi, typename M::Mask active) {
  if (!dome.texture) return dome.L;
  typename M::F s, t;
  latlong_coordinates<M>(to_dome<M>(dome, wi), &s, &t);
  return dome.L * latlong_lookup<M>(*dome.texture, s, t, active);
}

}  // namespace tessera
