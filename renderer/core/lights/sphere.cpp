// UsdLux SphereLight: uniform sampling of the cone the sphere subtends (lights/sphere.h,
// the sampler this file and the path stream's lanes share). treatAsPoint turns it into a
// point light of the same far-field intensity (I = L * pi * r^2).
#include <cmath>

#include "lights/light.h"
#include "lights/sphere.h"
#include "sampling/warp.h"

namespace tessera {

namespace {
SphereOf<ScalarMath> sphere(const LightInstance &l) { return {l.p0, l.radius, l.delta}; }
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
  const LightSampleOf<ScalarMath> s = sample_sphere_light<ScalarMath>(sphere(l), l.L, p, u.x, u.y, true);
  return to_light_sample(s, out);
}

float SphereLight::pdf(const LightInstance &l, Vec3 p, Vec3, float) { return sphere_light_pdf<ScalarMath>(sphere(l), p); }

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
