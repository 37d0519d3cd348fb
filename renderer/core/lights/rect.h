// UsdLux RectLight's sampling over a math policy (lights/light_sample.h): rect.cpp runs
// it on one point, the path stream on its lanes. Seen from near, the rectangle is
// sampled uniformly in its solid angle (Urena, Fajardo, King 2013, "An Area-Preserving
// Parametrization for Spherical Rectangles"); where that solid angle is too small for
// float's precision (a small or far rectangle, or one seen edge-on), uniformly by area,
// which is nearly as good there. The corner normals are the paper's closed forms and the
// angles between them come from half chords (spherical_triangle.h's angle_between),
// precise near 0 and pi, so float holds the solid angle to about 1e-6 sr.
#pragma once

#include "lights/light_sample.h"
#include "lights/spherical_triangle.h"

namespace tessera {

// Below this solid angle (sr) the rectangle is sampled by area: the solid angle's
// float error (a few 1e-7 per corner angle, summed) stays under 1e-4 of it above.
constexpr float kMinSphericalRect = 1e-2f;

// The rectangle centre +- u +- v (u, v its half axes) with unit normal n on its emitting
// side (both sides when two_sided), as a LightInstance of kind rect holds it.
template <class M>
struct RectOf {
  typename M::V centre, u, v, n;
  typename M::F area;
  typename M::Mask two_sided;
};

// The rectangle seen from p in the paper's local frame (x, y along its edges, z towards
// it): the corner at (x0, y0, z0), the far one at (x1, y1, z0), z0 < 0.
template <class M>
struct SphericalRectOf {
  typename M::V x, y, z;
  typename M::F x0, y0, x1, y1, z0;
  typename M::F b0, b1, k, solid_angle;
  typename M::Mask valid;  // whether to sample the solid angle (else by area)
};

template <class M>
inline SphericalRectOf<M> spherical_rect(const RectOf<M> &r, typename M::V p) {
  using F = typename M::F;
  using V = typename M::V;
  SphericalRectOf<M> s;
  const F half_x = M::sqrt(M::dot(r.u, r.u)), half_y = M::sqrt(M::dot(r.v, r.v));
  s.x = r.u / half_x;
  s.y = r.v / half_y;
  const V z = M::cross(s.x, s.y);
  const V d = r.centre - r.u - r.v - p;  // p to the corner
  const F z_dot = M::dot(d, z);
  const auto away = z_dot > 0;  // z points from p towards the rectangle: z0 < 0
  s.z = M::select(away, -z, z);
  s.z0 = M::select(away, -z_dot, z_dot);
  s.x0 = M::dot(d, s.x);
  s.y0 = M::dot(d, s.y);
  s.x1 = s.x0 + 2.0f * half_x;
  s.y1 = s.y0 + 2.0f * half_y;
  const F z0 = s.z0, zz = z0 * z0;
  // The inner normals of the planes through p and each edge (the paper's n0..n3).
  const F l0 = M::sqrt(zz + s.y0 * s.y0), l1 = M::sqrt(zz + s.x1 * s.x1);
  const F l2 = M::sqrt(zz + s.y1 * s.y1), l3 = M::sqrt(zz + s.x0 * s.x0);
  const V n0{F{}, z0 / l0, -s.y0 / l0}, n1{-z0 / l1, F{}, s.x1 / l1};
  const V n2{F{}, -z0 / l2, s.y1 / l2}, n3{z0 / l3, F{}, -s.x0 / l3};
  // The rectangle's angles on the sphere: g_i = acos(-n_i . n_i+1).
  const F g0 = angle_between<M>(n0, -n1), g1 = angle_between<M>(n1, -n2);
  const F g2 = angle_between<M>(n2, -n3), g3 = angle_between<M>(n3, -n0);
  s.b0 = n0.z;
  s.b1 = n2.z;
  s.k = 2.0f * kPi - g2 - g3;
  s.solid_angle = g0 + g1 - s.k;
  s.valid = (half_x > 0) & (half_y > 0) & (z0 < 0) & (s.solid_angle >= kMinSphericalRect) &
            M::is_finite(s.solid_angle);
  return s;
}

// Whether p sees the emitting side.
template <class M>
inline typename M::Mask rect_faces(const RectOf<M> &r, typename M::V p) {
  return r.two_sided | (M::dot(p - r.centre, r.n) > 0);
}

// A direction uniform in the solid angle of `s` (valid) from (ux, uy) in [0,1)^2: the
// local offset from p to the point it meets on the rectangle.
template <class M>
inline typename M::V sample_spherical_rect(const SphericalRectOf<M> &s, typename M::F ux, typename M::F uy) {
  using F = typename M::F;
  const F one = F{} + 1.0f;
  // The sub-rectangle [x0, xu] of solid angle ux * S: its x from the angle au.
  const F au = ux * s.solid_angle + s.k;
  F sin_au, cos_au;
  sincos_nonnegative<M>(au, &sin_au, &cos_au);
  const F fu = (cos_au * s.b0 - s.b1) / sin_au;
  F cu = M::select(fu < 0, -one, one) / M::sqrt(fu * fu + s.b0 * s.b0);
  cu = M::max(-one, M::min(one, cu));
  F xu = -(cu * s.z0) / M::sqrt(M::max(F{} + 1e-30f, 1.0f - cu * cu));
  xu = M::max(s.x0, M::min(s.x1, xu));
  // Then y uniform in the cosine h along the segment at xu.
  const F dd = M::sqrt(xu * xu + s.z0 * s.z0), dd2 = dd * dd;
  const F h0 = s.y0 / M::sqrt(dd2 + s.y0 * s.y0), h1 = s.y1 / M::sqrt(dd2 + s.y1 * s.y1);
  const F hv = h0 + uy * (h1 - h0), hv2 = hv * hv;
  const F yv = M::select(hv2 < 1.0f, (hv * dd) / M::sqrt(M::max(F{} + 1e-30f, 1.0f - hv2)), s.y1);
  return s.x * xu + s.y * yv + s.z * s.z0;
}

// A light sample of r, of radiance L, from p where `active`, from (ux, uy) in [0,1)^2.
template <class M>
inline LightSampleOf<M> sample_rect_light(const RectOf<M> &r, typename M::V L, typename M::V p, typename M::F ux,
                                          typename M::F uy, typename M::Mask active) {
  using F = typename M::F;
  using V = typename M::V;
  using Mask = typename M::Mask;
  active = active & rect_faces<M>(r, p);
  const SphericalRectOf<M> s = spherical_rect<M>(r, p);
  const Mask solid = active & s.valid;
  // Uniform by area where the solid angle is too small (or degenerate).
  const V q = r.centre + r.u * (2.0f * ux - 1.0f) + r.v * (2.0f * uy - 1.0f);
  LightSampleOf<M> out = area_sample<M>(p, q, r.n, r.two_sided, r.area, L, M::and_not(active, s.valid));
  if (M::any(solid)) {
    const V offset = sample_spherical_rect<M>(s, ux, uy);
    const F dist = M::sqrt(M::dot(offset, offset));
    out.wi = M::select(solid, offset / dist, out.wi);
    out.dist = M::select(solid, dist, out.dist);
    out.pdf = M::select(solid, 1.0f / s.solid_angle, out.pdf);
    out.ok = M::select(solid, dist > 0, out.ok);
  }
  return out;
}

// The density rect_light_sample gives direction wi from p, which meets the rectangle at
// distance dist.
template <class M>
inline typename M::F rect_light_pdf(const RectOf<M> &r, typename M::V p, typename M::V wi, typename M::F dist) {
  using F = typename M::F;
  const SphericalRectOf<M> s = spherical_rect<M>(r, p);
  const F by_area = area_pdf_to_solid_angle<M>(r.area, dist, flat_light_cosine<M>(r.n, wi, r.two_sided));
  return M::select(rect_faces<M>(r, p), M::select(s.valid, 1.0f / s.solid_angle, by_area), F{});
}

}  // namespace tessera
