// Emissive geometry: each emissive triangle is a light. Seen from a shading point it is
// sampled uniformly in solid angle (lights/spherical_triangle.h) unless it is far or
// subtends a tiny or huge angle, where uniform area sampling is the more precise choice.
#include <cmath>

#include "lights/area_light.h"
#include "lights/spherical_triangle.h"

namespace tessera {

namespace {

EmissiveTriangle<ScalarMath> emissive_triangle(const LightInstance &l) {
  return {l.p0, l.p1, l.p2, l.n, l.u, l.area, l.two_sided};  // l.u: the centroid
}

}  // namespace

bool TriangleLight::prepare(Vec3 p0, Vec3 p1, Vec3 p2, bool flip, bool two_sided, Vec3 emission,
                            LightInstance *l) {
  const Vec3 c = cross(p1 - p0, p2 - p0);
  const float len = length(c);
  if (!(len > 0)) return false;
  l->kind = LightKind::triangle;
  l->p0 = p0, l->p1 = p1, l->p2 = p2;
  l->n = (flip ? -c : c) / len;
  l->area = 0.5f * len;
  l->u = (p0 + p1 + p2) / 3.0f;
  l->L = emission;
  l->two_sided = two_sided;
  return true;
}

bool TriangleLight::sample(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  const TriangleSample<ScalarMath> s = sample_emissive_triangle<ScalarMath>(emissive_triangle(l), p, u.x, u.y, true);
  if (!s.ok) return false;
  out->wi = s.wi;
  out->dist = s.dist;
  out->Li = l.L;
  out->pdf = s.pdf;
  out->delta = false;
  return true;
}

float TriangleLight::pdf(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  const EmissiveTriangle<ScalarMath> t = emissive_triangle(l);
  if (!faces(t, p)) return 0;
  if (!seen_from_afar(t, p)) {
    const SphericalTriangle<ScalarMath> st = spherical_triangle<ScalarMath>(l.p0, l.p1, l.p2, p);
    if (st.valid) return 1 / st.area;
  }
  return flat_area_pdf(l, wi, dist);
}

Vec3 TriangleLight::radiance(const LightInstance &l, Vec3, Vec3 wi, float) { return flat_radiance(l, wi); }

// Rays hit emissive triangles as the mesh's own geometry (Scene::triangle_light).
bool TriangleLight::intersect(const LightInstance &, Vec3, Vec3, float, float, float *) { return false; }

float TriangleLight::power(const LightInstance &l, float) { return flat_power(l); }

// Unused: the mesh's BLAS bounds the triangle.
void TriangleLight::bounds(const LightInstance &, Vec3 *lo, Vec3 *hi) { *lo = *hi = Vec3(0); }

}  // namespace tessera
