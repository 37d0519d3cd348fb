// Emissive geometry: each emissive triangle is a light, sampled uniformly by area.
#include <cmath>

#include "lights/light.h"
#include "sampling/warp.h"

namespace tessera {

bool sample_triangle(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  Vec2 b = sample_uniform_triangle(u);
  Vec3 q = l.p0 * (1 - b.x - b.y) + l.p1 * b.x + l.p2 * b.y;
  Vec3 to = q - p;
  float dist = length(to);
  if (!(dist > 0)) return false;
  Vec3 wi = to / dist;
  float cos_l = l.two_sided ? abs_dot(l.n, wi) : -dot(l.n, wi);
  if (cos_l <= 0) return false;
  out->wi = wi;
  out->dist = dist;
  out->Li = l.L;
  out->pdf = area_pdf_to_solid_angle(l.area, dist, cos_l);
  out->delta = false;
  return out->pdf > 0;
}

}  // namespace tessera
