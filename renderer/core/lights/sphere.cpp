// UsdLux SphereLight: uniform sampling of the cone the sphere subtends (pbrt-v4 style,
// with the small-angle series so distant bulbs keep their precision). treatAsPoint turns
// it into a point light of the same far-field intensity (I = L * pi * r^2).
#include <cmath>

#include "lights/light.h"
#include "sampling/warp.h"

namespace tessera {

namespace {
// sin^2 of the cone half-angle below which 1 - cos is replaced by its Taylor series.
constexpr float kSmallCone = 0.00068523f;

float one_minus_cos_max(float sin2_max) {
  return sin2_max < kSmallCone ? sin2_max / 2 : 1 - safe_sqrt(1 - sin2_max);
}
}  // namespace

bool SphereLight::prepare(const Light &a, const Transform &xf, LightInstance *l) {
  l->p0 = xf.point(Vec3(0));
  // Radius scales with the transform's mean scale (non-uniform scale is not an ellipsoid here).
  l->radius = a.radius * float(std::cbrt(std::fabs(xf.det)));
  l->area = 4 * kPi * l->radius * l->radius;
  Vec3 L = a.radiance;
  if (a.normalize && l->area > 0) L = L / l->area;
  if (a.treat_as_point || l->radius <= 0) {
    l->delta = true;
    // Far-field intensity of the sphere; a zero-radius, unnormalised light is read as a
    // point light of intensity `radiance` (see docs/lights.md).
    l->L = l->radius > 0 ? L * (kPi * l->radius * l->radius) : (a.normalize ? a.radiance / (4 * kPi) : L);
  } else {
    l->L = L;
  }
  return true;
}

bool SphereLight::sample(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  Vec3 to_center = l.p0 - p;
  float dc2 = length_squared(to_center);
  if (l.delta) {
    if (dc2 == 0) return false;
    float dist = std::sqrt(dc2);
    out->wi = to_center / dist;
    out->dist = dist;
    out->Li = l.L / dc2;
    out->pdf = 1;
    out->delta = true;
    return true;
  }
  float r2 = l.radius * l.radius;
  if (dc2 <= r2) return false;  // inside the bulb: its outward emission cannot reach p
  float sin2_max = r2 / dc2;
  float cos_max = safe_sqrt(1 - sin2_max);
  float omc = one_minus_cos_max(sin2_max);
  float cos_t = (cos_max - 1) * u.x + 1;
  float sin2_t = 1 - cos_t * cos_t;
  if (sin2_max < kSmallCone) {
    sin2_t = sin2_max * u.x;
    cos_t = std::sqrt(1 - sin2_t);
  }
  // Angle at the sphere centre between the axis and the sampled surface point.
  float cos_alpha = sin2_t / std::sqrt(sin2_max) + cos_t * safe_sqrt(1 - sin2_t / sin2_max);
  float sin_alpha = safe_sqrt(1 - cos_alpha * cos_alpha);
  float phi = u.y * 2 * kPi;
  Frame f = Frame::from_normal(normalize(p - l.p0));
  Vec3 w = f.to_world(Vec3(sin_alpha * std::cos(phi), sin_alpha * std::sin(phi), cos_alpha));
  Vec3 q = l.p0 + w * l.radius;
  Vec3 d = q - p;
  float dist = length(d);
  if (dist == 0) return false;
  out->wi = d / dist;
  out->dist = dist;
  out->Li = l.L;
  out->pdf = 1 / (2 * kPi * omc);
  out->delta = false;
  return true;
}

float SphereLight::pdf(const LightInstance &l, Vec3 p, Vec3, float) {
  float dc2 = length_squared(l.p0 - p);
  float r2 = l.radius * l.radius;
  if (dc2 <= r2) return 0;
  return 1 / (2 * kPi * one_minus_cos_max(r2 / dc2));
}

// The bulb emits outwards only, and its intersection reports only hits from outside.
Vec3 SphereLight::radiance(const LightInstance &l, Vec3, Vec3, float) { return l.L; }

bool SphereLight::intersect(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t) {
  if (l.delta) return false;  // a point light has no surface to hit
  // Stable form (Haines et al., Ray Tracing Gems ch. 7): d is unit length.
  Vec3 f = o - l.p0;
  float b = -dot(f, d);
  Vec3 perp = f + d * b;
  float r2 = l.radius * l.radius;
  float disc = r2 - length_squared(perp);
  if (disc < 0) return false;
  float c = length_squared(f) - r2;
  if (c <= 0) return false;  // origin inside: only the inside of the surface is visible
  float q = b + std::copysign(std::sqrt(disc), b);
  // Only the entering root: the far one is the inside of the bulb, which emits nothing.
  float th = std::min(c / q, q);
  if (!(th > tmin && th < tmax)) return false;
  *t = th;
  return true;
}

float SphereLight::power(const LightInstance &l, float) {
  const float y = luminance(l.L);
  return l.delta ? 4 * kPi * y : kPi * y * l.area;
}

void SphereLight::bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi) {
  *lo = l.p0 - Vec3(l.radius);
  *hi = l.p0 + Vec3(l.radius);
}

}  // namespace tessera
