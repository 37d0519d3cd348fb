// Emissive geometry: each emissive triangle is a light. Seen from a shading point it is
// sampled uniformly in solid angle (Arvo 1995, "Stratified Sampling of Spherical
// Triangles", in pbrt-v4's robust form) unless it subtends a tiny or huge angle, where
// uniform area sampling is the more precise choice.
#include <cmath>

#include "lights/light.h"
#include "sampling/warp.h"

namespace tessera {

namespace {

// Below this solid angle spherical sampling loses precision; above it, the triangle
// covers so much of the sphere that its parametrisation degenerates (pbrt-v4's bounds).
constexpr float kMinSphericalArea = 3e-4f, kMaxSphericalArea = 6.22f;

float angle_between(Vec3 a, Vec3 b) {
  if (dot(a, b) < 0) return kPi - 2 * std::asin(std::min(1.0f, length(a + b) / 2));
  return 2 * std::asin(std::min(1.0f, length(b - a) / 2));
}

Vec3 gram_schmidt(Vec3 v, Vec3 w) { return v - w * dot(v, w); }

struct SphericalTriangle {
  Vec3 a, b, c;
  float alpha = 0, area = 0;
  bool valid = false;
};

SphericalTriangle spherical_triangle(const LightInstance &l, Vec3 p) {
  SphericalTriangle s;
  if (l.area < kNearTriangle * length_squared(l.u - p)) return s;  // l.u: the centroid
  Vec3 da = l.p0 - p, db = l.p1 - p, dc = l.p2 - p;
  float la = length(da), lb = length(db), lc = length(dc);
  if (!(la > 0 && lb > 0 && lc > 0)) return s;
  s.a = da / la, s.b = db / lb, s.c = dc / lc;
  Vec3 n_ab = cross(s.a, s.b), n_bc = cross(s.b, s.c), n_ca = cross(s.c, s.a);
  float l_ab = length(n_ab), l_bc = length(n_bc), l_ca = length(n_ca);
  if (!(l_ab > 0 && l_bc > 0 && l_ca > 0)) return s;
  n_ab = n_ab / l_ab, n_bc = n_bc / l_bc, n_ca = n_ca / l_ca;
  s.alpha = angle_between(n_ab, -n_ca);
  float beta = angle_between(n_bc, -n_ab), gamma = angle_between(n_ca, -n_bc);
  s.area = s.alpha + beta + gamma - kPi;
  s.valid = s.area >= kMinSphericalArea && s.area <= kMaxSphericalArea && std::isfinite(s.area);
  return s;
}

bool facing(const LightInstance &l, Vec3 p) { return l.two_sided || dot(p - l.p0, l.n) > 0; }

bool hit_triangle_plane(const LightInstance &l, Vec3 p, Vec3 wi, float *dist) {
  float denom = dot(wi, l.n);
  if (denom == 0) return false;
  float t = dot(l.p0 - p, l.n) / denom;
  if (!(t > 0)) return false;
  *dist = t;
  return true;
}

}  // namespace

bool sample_triangle(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  if (!facing(l, p)) return false;
  SphericalTriangle st = spherical_triangle(l, p);
  if (st.valid) {
    // Arvo's construction: pick the sub-triangle of area u.x * A, then a point on its edge.
    const Vec3 a = st.a, b = st.b, c = st.c;
    const float ap_pi = kPi + u.x * st.area;  // area of the sub-triangle plus pi
    const float cos_alpha = std::cos(st.alpha), sin_alpha = std::sin(st.alpha);
    const float sin_phi = std::sin(ap_pi) * cos_alpha - std::cos(ap_pi) * sin_alpha;
    const float cos_phi = std::cos(ap_pi) * cos_alpha + std::sin(ap_pi) * sin_alpha;
    const float k1 = cos_phi + cos_alpha;
    const float k2 = sin_phi - sin_alpha * dot(a, b);
    float cos_bp = (k2 + difference_of_products(k2, cos_phi, k1, sin_phi) * cos_alpha) /
                   ((k2 * sin_phi + k1 * cos_phi) * sin_alpha);
    cos_bp = std::clamp(cos_bp, -1.0f, 1.0f);
    const float sin_bp = safe_sqrt(1 - cos_bp * cos_bp);
    Vec3 ca = gram_schmidt(c, a);
    if (length_squared(ca) == 0) return false;
    const Vec3 cp = a * cos_bp + normalize(ca) * sin_bp;
    const float cos_t = 1 - u.y * (1 - dot(cp, b));
    const float sin_t = safe_sqrt(1 - cos_t * cos_t);
    Vec3 cpb = gram_schmidt(cp, b);
    if (length_squared(cpb) == 0) return false;
    const Vec3 wi = normalize(b * cos_t + normalize(cpb) * sin_t);
    float dist;
    if (!hit_triangle_plane(l, p, wi, &dist)) return false;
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
  SphericalTriangle st = spherical_triangle(l, p);
  if (st.valid) return 1 / st.area;
  return area_pdf_to_solid_angle(l.area, dist, l.two_sided ? abs_dot(l.n, wi) : -dot(l.n, wi));
}

}  // namespace tessera
