// UsdLux CylinderLight's sampling and density over a math policy (lights/light_sample.h):
// cylinder.cpp runs them on one point, the path stream on its lanes. The lateral surface
// is sampled uniformly by area (sin and cos of the angle about the axis by polynomials);
// treatAsLine makes it a line light (a delta) of intensity k sin(theta) per unit length.
#pragma once

#include "lights/light_sample.h"

namespace tessera {

// Centre p0, half-axis u (half the length), unit radial frame v n, radius, lateral area;
// a line light where `line`.
template <class M>
struct CylinderOf {
  typename M::V p0, u, v, n;
  typename M::F radius, area;
  typename M::Mask line;
};

template <class M>
inline LightSampleOf<M> sample_cylinder_light(const CylinderOf<M> &c, typename M::V L, typename M::V p,
                                              typename M::F ux, typename M::F uy, typename M::Mask active) {
  using F = typename M::F;
  using V = typename M::V;
  const V on_axis = c.p0 + c.u * (2.0f * ux - 1.0f);
  // The surface: a point uniform by area, its outward normal the radial direction.
  F s, co;
  sincos_nonnegative<M>((2.0f * kPi) * uy, &s, &co);
  const V radial = c.v * co + c.n * s;
  LightSampleOf<M> out =
      area_sample<M>(p, on_axis + radial * c.radius, radial, typename M::Mask{}, c.area, L, M::and_not(active, c.line));
  const typename M::Mask line = active & c.line;
  if (M::any(line)) {
    // A point uniform on the segment; the estimate is divided by its pdf (1 / length)
    // here, so the sample is returned as a delta.
    const V to = on_axis - p;
    const F d2 = M::dot(to, to);
    const F dist = M::sqrt(d2);
    const V wi = to / dist;
    const V across = M::cross(normalized<M>(c.u), wi);
    const F sin_t = M::sqrt(M::dot(across, across));
    out.wi = M::select(line, wi, out.wi);
    out.dist = M::select(line, dist, out.dist);
    out.Li = M::select(line, L * (sin_t * 2.0f * M::sqrt(M::dot(c.u, c.u)) / d2), out.Li);
    out.pdf = M::select(line, F{} + 1.0f, out.pdf);
    out.delta = line;
    out.ok = M::select(line, d2 > 0.0f, out.ok);
  }
  return out;
}

// The density sample_cylinder_light gives the direction wi from p, which meets the
// surface at distance dist.
template <class M>
inline typename M::F cylinder_light_pdf(const CylinderOf<M> &c, typename M::V p, typename M::V wi,
                                        typename M::F dist) {
  const typename M::V q = p + wi * dist - c.p0;
  const typename M::V radial = q - c.u * (M::dot(q, c.u) / M::dot(c.u, c.u));
  return area_pdf_to_solid_angle<M>(c.area, dist, -M::dot(normalized<M>(radial), wi));
}

}  // namespace tessera
