// Light samples of an emissive triangle: uniform in its solid angle when seen from near
// (a spherical triangle: Arvo 1995, "Stratified Sampling of Spherical Triangles", in
// pbrt-v4's robust form), uniform on its area from afar. Written once over a math policy
// (math/polynomial_trig.h): triangle.cpp runs it on one point (ScalarMath), the path
// stream on its lanes (lanes::LaneMath), with the same operations, so the same bits.
// Within a branch every step is computed, and masks say which results stand.
#pragma once

#include "math/polynomial_trig.h"
#include "math/vec.h"

namespace tessera {

// An emissive triangle whose area is below this times the squared distance from the
// shading point to its centroid looks nearly the same from every point of it: it is
// sampled by area there, which is as good and skips the spherical trigonometry.
constexpr float kNearTriangle = 0.1f;

// Below this solid angle spherical sampling loses precision; above it, the triangle
// covers so much of the sphere that its parametrisation degenerates (pbrt-v4's bounds).
constexpr float kMinSphericalArea = 3e-4f, kMaxSphericalArea = 6.22f;

template <class M>
struct SphericalTriangle {
  typename M::V a, b, c;  // the corners' directions from the point
  typename M::F alpha, area;  // the angle at a, and the solid angle
  typename M::Mask valid;  // whether to sample the solid angle (else by area)
};

// The angle between unit vectors a and b, precise near 0 and pi alike.
template <class M>
inline typename M::F angle_between(typename M::V a, typename M::V b) {
  using F = typename M::F;
  const auto obtuse = M::dot(a, b) < 0;
  const typename M::V sum = a + b, diff = b - a;
  const F half_chord = M::select(obtuse, M::sqrt(M::dot(sum, sum)), M::sqrt(M::dot(diff, diff))) / 2;
  const F angle = 2 * asin_unit<M>(M::select(half_chord < 1, half_chord, F{} + 1));
  return M::select(obtuse, kPi - angle, angle);
}

// Triangle p0 p1 p2 seen from p.
template <class M>
inline SphericalTriangle<M> spherical_triangle(typename M::V p0, typename M::V p1, typename M::V p2,
                                               typename M::V p) {
  using F = typename M::F;
  using V = typename M::V;
  SphericalTriangle<M> s;
  const V da = p0 - p, db = p1 - p, dc = p2 - p;
  const F la = M::sqrt(M::dot(da, da)), lb = M::sqrt(M::dot(db, db)), lc = M::sqrt(M::dot(dc, dc));
  s.a = da / la, s.b = db / lb, s.c = dc / lc;
  V n_ab = M::cross(s.a, s.b), n_bc = M::cross(s.b, s.c), n_ca = M::cross(s.c, s.a);
  const F l_ab = M::sqrt(M::dot(n_ab, n_ab)), l_bc = M::sqrt(M::dot(n_bc, n_bc)), l_ca = M::sqrt(M::dot(n_ca, n_ca));
  n_ab = n_ab / l_ab, n_bc = n_bc / l_bc, n_ca = n_ca / l_ca;
  s.alpha = angle_between<M>(n_ab, -n_ca);
  const F beta = angle_between<M>(n_bc, -n_ab), gamma = angle_between<M>(n_ca, -n_bc);
  s.area = s.alpha + beta + gamma - kPi;
  s.valid = (la > 0) & (lb > 0) & (lc > 0) & (l_ab > 0) & (l_bc > 0) & (l_ca > 0) & (s.area >= kMinSphericalArea) &
            (s.area <= kMaxSphericalArea) & M::is_finite(s.area);
  return s;
}

// A direction uniform in the solid angle of `s` (valid) from u, and its distance to the
// triangle's plane (point p0, normal n). *ok says where a direction was found.
template <class M>
inline typename M::V sample_spherical_triangle(const SphericalTriangle<M> &s, typename M::F ux, typename M::F uy,
                                               typename M::V p0, typename M::V n, typename M::V p,
                                               typename M::F *dist, typename M::Mask *ok) {
  using F = typename M::F;
  using V = typename M::V;
  auto gram_schmidt = [](V v, V w) { return v - w * M::dot(v, w); };
  auto normalize = [](V v) { return v / M::sqrt(M::dot(v, v)); };
  // Arvo's construction: the sub-triangle of area ux * A, then a point on its edge.
  const V a = s.a, b = s.b, c = s.c;
  const F ap_pi = kPi + ux * s.area;  // the sub-triangle's area plus pi
  F sin_alpha, cos_alpha, sin_ap, cos_ap;
  sincos_nonnegative<M>(s.alpha, &sin_alpha, &cos_alpha);
  sincos_nonnegative<M>(ap_pi, &sin_ap, &cos_ap);
  const F sin_phi = sin_ap * cos_alpha - cos_ap * sin_alpha;
  const F cos_phi = cos_ap * cos_alpha + sin_ap * sin_alpha;
  const F k1 = cos_phi + cos_alpha;
  const F k2 = sin_phi - sin_alpha * M::dot(a, b);
  F cos_bp = (k2 + M::difference_of_products(k2, cos_phi, k1, sin_phi) * cos_alpha) /
             ((k2 * sin_phi + k1 * cos_phi) * sin_alpha);
  cos_bp = M::select(cos_bp < -1, F{} - 1, M::select(1 < cos_bp, F{} + 1, cos_bp));  // std::clamp
  const F one_minus_bp = 1 - cos_bp * cos_bp;
  const F sin_bp = M::sqrt(M::select(0 < one_minus_bp, one_minus_bp, F{}));  // safe_sqrt
  const V ca = gram_schmidt(c, a);
  const V cp = a * cos_bp + normalize(ca) * sin_bp;
  const F cos_t = 1 - uy * (1 - M::dot(cp, b));
  const F one_minus_t = 1 - cos_t * cos_t;
  const F sin_t = M::sqrt(M::select(0 < one_minus_t, one_minus_t, F{}));
  const V cpb = gram_schmidt(cp, b);
  const V wi = normalize(b * cos_t + normalize(cpb) * sin_t);
  // Where wi meets the triangle's plane.
  const F denom = M::dot(wi, n);
  *dist = M::dot(p0 - p, n) / denom;
  *ok = (M::dot(ca, ca) != 0) & (M::dot(cpb, cpb) != 0) & (denom != 0) & (*dist > 0);
  return wi;
}

// An emissive triangle (a LightInstance of kind triangle) as the sampler reads it.
template <class M>
struct EmissiveTriangle {
  typename M::V p0, p1, p2, n, centroid;
  typename M::F area;
  typename M::Mask two_sided;
};

// Whether p sees the triangle's emitting side, and whether it sees it from afar.
template <class M>
inline typename M::Mask faces(const EmissiveTriangle<M> &t, typename M::V p) {
  return t.two_sided | (M::dot(p - t.p0, t.n) > 0);
}
template <class M>
inline typename M::Mask seen_from_afar(const EmissiveTriangle<M> &t, typename M::V p) {
  const typename M::V to_centroid = t.centroid - p;
  return t.area < kNearTriangle * M::dot(to_centroid, to_centroid);
}

template <class M>
struct TriangleSample {
  typename M::V wi;
  typename M::F dist, pdf;  // pdf: solid angle
  typename M::Mask ok;
};

// A light sample of t from p where `active`, from (ux, uy) in [0,1)^2.
template <class M>
inline TriangleSample<M> sample_emissive_triangle(const EmissiveTriangle<M> &t, typename M::V p,
                                                  typename M::F ux, typename M::F uy, typename M::Mask active) {
  using F = typename M::F;
  using V = typename M::V;
  using Mask = typename M::Mask;
  TriangleSample<M> r{};
  r.ok = Mask{};
  const Mask facing = active & faces(t, p);
  const Mask afar = seen_from_afar(t, p);
  Mask by_area = facing & afar;
  const Mask near = M::and_not(facing, afar);
  if (M::any(near)) {
    const SphericalTriangle<M> st = spherical_triangle<M>(t.p0, t.p1, t.p2, p);
    const Mask solid_angle = near & st.valid;
    F dist;
    Mask found;
    const V wi = sample_spherical_triangle<M>(st, ux, uy, t.p0, t.n, p, &dist, &found);
    r.ok = M::select(solid_angle, found, r.ok);
    r.wi = M::select(solid_angle, wi, r.wi);
    r.dist = M::select(solid_angle, dist, r.dist);
    r.pdf = M::select(solid_angle, 1 / st.area, r.pdf);
    by_area = by_area | M::and_not(near, st.valid);  // too small or too large a solid angle
  }
  if (M::any(by_area)) {
    // A uniform point (sample_uniform_triangle), then area_light.h's area_sample.
    const auto lower = ux < uy;
    const F b0 = M::select(lower, ux / 2.0f, ux - uy / 2.0f);
    const F b1 = M::select(lower, uy - ux / 2.0f, uy / 2.0f);
    const V to = t.p0 * (1.0f - b0 - b1) + t.p1 * b0 + t.p2 * b1 - p;
    const F dist = M::sqrt(M::dot(to, to));
    const V wi = to / dist;
    const F cos_l = M::select(t.two_sided, M::abs(M::dot(t.n, wi)), -M::dot(t.n, wi));
    const F pdf = M::select((t.area <= 0) | (cos_l <= 0), F{}, dist * dist / (cos_l * t.area));
    r.ok = M::select(by_area, (dist > 0) & (cos_l > 0) & (pdf > 0), r.ok);
    r.wi = M::select(by_area, wi, r.wi);
    r.dist = M::select(by_area, dist, r.dist);
    r.pdf = M::select(by_area, pdf, r.pdf);
  }
  return r;
}

}  // namespace tessera
