// Emissive geometry: each emissive triangle is a light. Seen from a shading point it is
// sampled uniformly in solid angle (lights/spherical_triangle.h) unless it is far or
// subtends a tiny or huge angle, where uniform area sampling is the more precise choice.
#include <cmath>

#include "lights/light.h"
#include "lights/spherical_triangle.h"
#include "sampling/warp.h"

namespace tessera {

namespace {

bool facing(const LightInstance &l, Vec3 p) { return l.two_sided || dot(p - l.p0, l.n) > 0; }

// The triangle from p as a spherical triangle, valid where it is to be sampled by solid
// angle: not when seen from afar (kNearTriangle, area sampling is then as good and cheaper).
SphericalTriangle<ScalarMath> spherical_triangle(const LightInstance &l, Vec3 p) {
  if (l.area < kNearTriangle * length_squared(l.u - p)) {  // l.u: the centroid
    SphericalTriangle<ScalarMath> far{};
    far.valid = false;
    return far;
  }
  return tessera::spherical_triangle<ScalarMath>(l.p0, l.p1, l.p2, p);
}

}  // namespace

bool sample_triangle(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  if (!facing(l, p)) return false;
  const SphericalTriangle<ScalarMath> st = spherical_triangle(l, p);
  if (st.valid) {
    float dist;
    bool ok;
    const Vec3 wi = sample_spherical_triangle<ScalarMath>(st, u.x, u.y, l.p0, l.n, p, &dist, &ok);
    if (!ok) return false;
    out->wi = wi;
    out->dist = dist;
    out->Li = l.L;
    out->pdf = 1 / st.area;
    out->delta = false;
    return true;
  }
  Vec2 bc = sample_uniform_triangle(u);
  return area_sample(l, p, l.p0 * (1 - bc.x - bc.y) + l.p1 * bc.x + l.p2 * bc.y, l.n, l.two_sided, out);
}

float pdf_triangle(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  if (!facing(l, p)) return 0;
  const SphericalTriangle<ScalarMath> st = spherical_triangle(l, p);
  if (st.valid) return 1 / st.area;
  return area_pdf_to_solid_angle(l.area, dist, l.two_sided ? abs_dot(l.n, wi) : -dot(l.n, wi));
}

}  // namespace tessera
