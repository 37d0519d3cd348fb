// UsdLux RectLight: a one-sided rectangle in the light's XY plane emitting along -Z,
// sampled uniformly in solid angle from near and by area where that solid angle is small
// (lights/rect.h, the sampler this file and the path stream's lanes share).
// With `inputs:texture:file` the image modulates the radiance across the rectangle in
// UsdLux's orientation: the image's first texel (top left) at the light's (+X, +Y)
// corner, its last (bottom right) at (-X, -Y), so the image reads unmirrored from the
// front (-Z side). Sampling stays uniform in solid angle; the texture only weighs the
// samples.
#include <cmath>

#include "lights/area_light.h"
#include "lights/rect.h"
#include "sampling/warp.h"

namespace tessera {

namespace {

RectOf<ScalarMath> rect(const LightInstance &l) { return {l.p0, l.u, l.v, l.n, l.area, l.two_sided}; }

// The radiance at point q of the rectangle (the texture's texel there, times L).
Vec3 radiance_at(const LightInstance &l, Vec3 q) {
  if (!l.texture) return l.L;
  const Vec3 d = q - l.p0;
  const float x = dot(d, l.u) / dot(l.u, l.u), y = dot(d, l.v) / dot(l.v, l.v);  // [-1, 1]
  return l.L * l.texture->lookup(0.5f - 0.5f * x, 0.5f - 0.5f * y, false);
}

}  // namespace

bool RectLight::prepare(const Light &a, const Transform &xf, LightInstance *l) {
  l->p0 = xf.point(Vec3(0));
  l->u = xf.vector(Vec3(a.width / 2, 0, 0));
  l->v = xf.vector(Vec3(0, a.height / 2, 0));
  l->n = normalize(xf.normal(Vec3(0, 0, -1)));
  l->area = 4 * length(cross(l->u, l->v));
  if (!(l->area > 0)) return false;
  l->L = a.normalize ? a.radiance / l->area : a.radiance;
  if (l->texture && !(luminance(l->texture->mean_area()) > 0)) return false;  // a black image
  return true;
}

bool RectLight::sample(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  const LightSampleOf<ScalarMath> s = sample_rect_light<ScalarMath>(rect(l), l.L, p, u.x, u.y, true);
  if (!to_light_sample(s, out)) return false;
  if (l.texture) out->Li = radiance_at(l, p + s.wi * s.dist);
  return true;
}

Vec3 RectLight::radiance(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  if (!l.texture) return flat_radiance(l, wi);
  return (l.two_sided || dot(l.n, wi) < 0) ? radiance_at(l, p + wi * dist) : Vec3(0);
}

float RectLight::pdf(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  return rect_light_pdf<ScalarMath>(rect(l), p, wi, dist);
}

bool RectLight::intersect(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t) {
  float denom = dot(d, l.n);
  if (denom == 0) return false;
  float th = dot(l.p0 - o, l.n) / denom;
  if (!(th > tmin && th < tmax)) return false;
  Vec3 q = o + d * th - l.p0;
  if (std::fabs(dot(q, l.u)) > dot(l.u, l.u) || std::fabs(dot(q, l.v)) > dot(l.v, l.v)) return false;
  *t = th;
  return true;
}

float RectLight::power(const LightInstance &l, float) {
  return l.texture ? flat_power(l) * luminance(l.L * l.texture->mean_area()) / luminance(l.L) : flat_power(l);
}

void RectLight::bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi) { parallelogram_bounds(l, lo, hi); }

}  // namespace tessera
