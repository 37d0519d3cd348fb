// What the flat and the uniformly sampled area lights share (pbrt-v4's DiffuseAreaLight
// over its shapes): the area measure in solid angle, a sample from a point on the light,
// one-sided emission, power and the bounds of a parallelogram.
#pragma once

#include <cmath>

#include "lights/light.h"
#include "lights/light_sample.h"

namespace tessera {

// Area-measure sampling converted to solid angle: shared by disk, cylinder and triangles
// (lights/light_sample.h's, on one value).
inline float area_pdf_to_solid_angle(float area, float dist, float cos_light) {
  return area_pdf_to_solid_angle<ScalarMath>(area, dist, cos_light);
}

// The solid-angle density at p of a point drawn uniformly on a flat light's area, hit
// along wi at distance dist (both sides emit when two_sided).
inline float flat_area_pdf(const LightInstance &l, Vec3 wi, float dist) {
  return area_pdf_to_solid_angle(l.area, dist, l.two_sided ? abs_dot(l.n, wi) : -dot(l.n, wi));
}

// Fills a light sample for point q, drawn uniformly on the light's area, with surface
// normal n there (both sides emit when two_sided): light_sample.h's area_sample.
inline bool area_sample(const LightInstance &l, Vec3 p, Vec3 q, Vec3 n, bool two_sided, LightSample *out) {
  const LightSampleOf<ScalarMath> s = area_sample<ScalarMath>(p, q, n, two_sided, l.area, l.L, true);
  return to_light_sample(s, out);
}

// A flat light emits along its normal n, and backwards too when two_sided.
inline Vec3 flat_radiance(const LightInstance &l, Vec3 wi) {
  return (l.two_sided || dot(l.n, wi) < 0) ? l.L : Vec3(0);
}

// A flat Lambertian emitter radiates pi L per unit area from each emitting side.
inline float flat_power(const LightInstance &l) {
  return kPi * luminance(l.L) * l.area * (l.two_sided ? 2 : 1);
}

// The box around the parallelogram p0 +- u +- v (rect and disk).
inline void parallelogram_bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi) {
  Vec3 e(std::fabs(l.u.x) + std::fabs(l.v.x), std::fabs(l.u.y) + std::fabs(l.v.y),
         std::fabs(l.u.z) + std::fabs(l.v.z));
  *lo = l.p0 - e;
  *hi = l.p0 + e;
}

}  // namespace tessera
