// UsdLux DistantLight's sampling over a math policy (lights/light_sample.h): distant.cpp
// runs it on one point, the path stream on its lanes. Directions uniform in the cone of
// half-angle acos(cos_max) about n (towards the light); angle 0 is a delta light.
#pragma once

#include "lights/light_sample.h"
#include "sampling/warp.h"

namespace tessera {

template <class M>
struct DistantOf {
  typename M::V n;  // towards the light
  typename M::F cos_max, solid_angle;
  typename M::Mask delta;
};

template <class M>
inline LightSampleOf<M> sample_distant_light(const DistantOf<M> &d, typename M::V L, typename M::F ux,
                                             typename M::F uy, typename M::Mask active) {
  using F = typename M::F;
  LightSampleOf<M> out;
  out.dist = F{} + kInf;
  out.Li = L;
  out.delta = d.delta;
  out.ok = active;
  out.wi = d.n;
  out.pdf = F{} + 1.0f;
  const typename M::Mask cone = M::and_not(active, d.delta);
  if (M::any(cone)) {
    const typename M::Frame f = M::Frame::from_normal(d.n);
    out.wi = M::select(cone, f.to_world(sample_uniform_cone<M>(ux, uy, d.cos_max)), out.wi);
    out.pdf = M::select(cone, 1.0f / d.solid_angle, out.pdf);
  }
  return out;
}

}  // namespace tessera
