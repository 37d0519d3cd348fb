// UsdLux DiskLight: a one-sided disk in the light's XY plane emitting along -Z, sampled
// uniformly by area through the concentric map (lights/disk.h, shared with the path
// stream's lanes).
#include <cmath>

#include "lights/area_light.h"
#include "lights/disk.h"
#include "sampling/warp.h"

namespace tessera {

bool DiskLight::prepare(const Light &a, const Transform &xf, LightInstance *l) {
  l->p0 = xf.point(Vec3(0));
  l->u = xf.vector(Vec3(a.radius, 0, 0));
  l->v = xf.vector(Vec3(0, a.radius, 0));
  l->n = normalize(xf.normal(Vec3(0, 0, -1)));
  l->area = kPi * length(cross(l->u, l->v));
  if (!(l->area > 0)) return false;
  l->L = a.normalize ? a.radiance / l->area : a.radiance;
  return true;
}

bool DiskLight::sample(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  const LightSampleOf<ScalarMath> s = sample_disk_light<ScalarMath>({l.p0, l.u, l.v, l.n, l.area}, l.L, p, u.x, u.y, true);
  return to_light_sample(s, out);
}

float DiskLight::pdf(const LightInstance &l, Vec3, Vec3 wi, float dist) { return flat_area_pdf(l, wi, dist); }

Vec3 DiskLight::radiance(const LightInstance &l, Vec3, Vec3 wi, float) { return flat_radiance(l, wi); }

bool DiskLight::intersect(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t) {
  float denom = dot(d, l.n);
  if (denom == 0) return false;
  float th = dot(l.p0 - o, l.n) / denom;
  if (!(th > tmin && th < tmax)) return false;
  Vec3 q = o + d * th - l.p0;
  float x = dot(q, l.u) / dot(l.u, l.u), y = dot(q, l.v) / dot(l.v, l.v);
  if (x * x + y * y > 1) return false;
  *t = th;
  return true;
}

float DiskLight::power(const LightInstance &l, float) { return flat_power(l); }

void DiskLight::bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi) { parallelogram_bounds(l, lo, hi); }

}  // namespace tessera
