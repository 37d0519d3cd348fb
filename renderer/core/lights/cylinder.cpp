// UsdLux CylinderLight: the lateral surface of a cylinder along the light's X axis,
// emitting outwards (no end caps), sampled uniformly by area. treatAsLine turns it into
// a line light with the cylinder's far field: intensity per unit length k sin(theta)
// with k = 2 r L (its projected width times its radiance). Sampling and density are
// lights/cylinder.h's templates, shared with the path stream's lanes.
#include <cmath>

#include "lights/area_light.h"
#include "lights/cylinder.h"

namespace tessera {

namespace {

CylinderOf<ScalarMath> cylinder(const LightInstance &l) { return {l.p0, l.u, l.v, l.n, l.radius, l.area, l.delta}; }

}  // namespace

bool CylinderLight::prepare(const Light &a, const Transform &xf, LightInstance *l) {
  l->p0 = xf.point(Vec3(0));
  l->u = xf.vector(Vec3(a.length / 2, 0, 0));
  // Radius follows the mean scale of the two radial axes.
  float ry = length(xf.vector(Vec3(0, 1, 0))), rz = length(xf.vector(Vec3(0, 0, 1)));
  l->radius = a.radius * 0.5f * (ry + rz);
  float half_len = length(l->u);
  if (!(half_len > 0) || (!(l->radius > 0) && !a.treat_as_point)) return false;
  Frame f = Frame::from_normal(l->u / half_len);
  l->v = f.s;
  l->n = f.t;
  l->area = 2 * kPi * l->radius * 2 * half_len;
  l->L = a.normalize ? a.radiance / l->area : a.radiance;
  if (a.treat_as_point) {
    l->delta = true;
    // Line of intensity k sin(theta) per unit length; a zero-radius light reads
    // `radiance` as k (normalised: power pi L, like every normalised light).
    if (l->radius > 0)
      l->L = l->L * (2 * l->radius);
    else
      l->L = a.normalize ? a.radiance / (kPi * 2 * half_len) : a.radiance;
  }
  return true;
}

bool CylinderLight::sample(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  return to_light_sample(sample_cylinder_light<ScalarMath>(cylinder(l), l.L, p, u.x, u.y, true), out);
}

float CylinderLight::pdf(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  return cylinder_light_pdf<ScalarMath>(cylinder(l), p, wi, dist);
}

// The surface emits outwards only, and its intersection reports only hits from outside.
Vec3 CylinderLight::radiance(const LightInstance &l, Vec3, Vec3, float) { return l.L; }

bool CylinderLight::intersect(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t) {
  if (l.delta) return false;  // a line light has no surface to hit
  float half_len = length(l.u);
  Vec3 axis = l.u / half_len;
  Vec3 f = o - l.p0;
  // Project onto the plane perpendicular to the axis and solve |f_p + t d_p|^2 = r^2.
  Vec3 dp = d - axis * dot(d, axis);
  Vec3 fp = f - axis * dot(f, axis);
  float A = dot(dp, dp);
  if (A == 0) return false;
  float B = dot(fp, dp);
  float C = dot(fp, fp) - l.radius * l.radius;
  if (C <= 0) return false;  // inside: the surface emits outwards only
  float disc = B * B - A * C;
  if (disc < 0) return false;
  float q = -(B + std::copysign(std::sqrt(disc), B));
  // Only the entering root: the exit point is on the inside, which emits nothing.
  float th = std::min(q / A, C / q);
  if (!(th > tmin && th < tmax)) return false;
  if (std::fabs(dot(f + d * th, axis)) > half_len) return false;
  *t = th;
  return true;
}

float CylinderLight::power(const LightInstance &l, float) {
  const float y = luminance(l.L);
  // A line of intensity k sin(theta) per unit length radiates k pi^2 per unit length.
  if (l.delta) return y * kPi * kPi * 2 * length(l.u);
  return kPi * y * l.area;
}

void CylinderLight::bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi) {
  Vec3 e = Vec3(std::fabs(l.u.x), std::fabs(l.u.y), std::fabs(l.u.z)) + Vec3(l.radius);
  *lo = l.p0 - e;
  *hi = l.p0 + e;
}

}  // namespace tessera
