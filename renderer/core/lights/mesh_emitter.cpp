// Emissive geometry: each emissive triangle is a light. Seen from a shading point it is
// sampled uniformly in solid angle (lights/spherical_triangle.h) unless it is far or
// subtends a tiny or huge angle, where uniform area sampling is the more precise choice.
#include <cmath>

#include "lights/light.h"
#include "lights/spherical_triangle.h"

namespace tessera {

namespace {

EmissiveTriangle<ScalarMath> emissive_triangle(const LightInstance &l) {
  return {l.p0, l.p1, l.p2, l.n, l.u, l.area, l.two_sided};  // l.u: the centroid
}

}  // namespace

bool sample_triangle(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  const TriangleSample<ScalarMath> s = sample_emissive_triangle<ScalarMath>(emissive_triangle(l), p, u.x, u.y, true);
  if (!s.ok) return false;
  out->wi = s.wi;
  out->dist = s.dist;
  out->Li = l.L;
  out->pdf = s.pdf;
  out->delta = false;
  return true;
}

float pdf_triangle(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  const EmissiveTriangle<ScalarMath> t = emissive_triangle(l);
  if (!faces(t, p)) return 0;
  if (!seen_from_afar(t, p)) {
    const SphericalTriangle<ScalarMath> st = spherical_triangle<ScalarMath>(l.p0, l.p1, l.p2, p);
    if (st.valid) return 1 / st.area;
  }
  return area_pdf_to_solid_angle(l.area, dist, l.two_sided ? abs_dot(l.n, wi) : -dot(l.n, wi));
}

}  // namespace tessera
