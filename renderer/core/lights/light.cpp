// Dispatch over light kinds and the pieces shared between them.
#include "lights/light.h"

#include <cmath>

#include "sampling/warp.h"

namespace tessera {

bool area_sample(const LightInstance &l, Vec3 p, Vec3 q, Vec3 n, bool two_sided, LightSample *out) {
  Vec3 to = q - p;
  float dist = length(to);
  if (!(dist > 0)) return false;
  Vec3 wi = to / dist;
  float cos_l = two_sided ? abs_dot(n, wi) : -dot(n, wi);
  if (cos_l <= 0) return false;
  out->wi = wi;
  out->dist = dist;
  out->Li = l.L;
  out->pdf = area_pdf_to_solid_angle(l.area, dist, cos_l);
  out->delta = false;
  return out->pdf > 0;
}

bool is_infinite(const LightInstance &l) {
  return l.kind == LightKind::distant || l.kind == LightKind::dome;
}

bool prepare_light(const Light &a, LightInstance *out) {
  Transform xf = Transform::from_usd(a.xform);
  LightInstance l{};
  l.kind = a.kind;
  l.diffuse = a.diffuse;
  l.specular = a.specular;
  l.camera_visible = a.camera_visible;
  l.prim_id = a.prim_id;
  bool ok = false;
  switch (a.kind) {
    case LightKind::sphere: ok = prepare_sphere(a, xf, &l); break;
    case LightKind::rect: ok = prepare_rect(a, xf, &l); break;
    case LightKind::disk: ok = prepare_disk(a, xf, &l); break;
    case LightKind::cylinder: ok = prepare_cylinder(a, xf, &l); break;
    case LightKind::distant: ok = prepare_distant(a, xf, &l); break;
    case LightKind::dome:
      l.L = a.radiance;
      l.camera_visible = a.camera_visible;
      ok = true;
      break;
    case LightKind::triangle: ok = false; break;  // built from emissive meshes, not authored
  }
  if (!ok || is_black(l.L) || !is_finite(l.L)) return false;
  *out = l;
  return true;
}

bool sample_light(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  switch (l.kind) {
    case LightKind::sphere: return sample_sphere(l, p, u, out);
    case LightKind::rect: return sample_rect(l, p, u, out);
    case LightKind::disk: return sample_disk(l, p, u, out);
    case LightKind::cylinder: return sample_cylinder(l, p, u, out);
    case LightKind::distant: return sample_distant(l, p, u, out);
    case LightKind::dome: return sample_dome(l, p, u, out);
    case LightKind::triangle: return sample_triangle(l, p, u, out);
  }
  return false;
}

float light_pdf(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  if (l.delta) return 0;
  switch (l.kind) {
    case LightKind::sphere: return pdf_sphere(l, p, wi, dist);
    case LightKind::rect: return pdf_rect(l, p, wi, dist);
    case LightKind::disk:
      return area_pdf_to_solid_angle(l.area, dist, l.two_sided ? abs_dot(l.n, wi) : -dot(l.n, wi));
    case LightKind::triangle: return pdf_triangle(l, p, wi, dist);
    case LightKind::cylinder: {
      Vec3 q = p + wi * dist - l.p0;
      Vec3 radial = q - l.u * (dot(q, l.u) / dot(l.u, l.u));
      return area_pdf_to_solid_angle(l.area, dist, -dot(normalize(radial), wi));
    }
    case LightKind::distant: return pdf_distant(l, wi);
    case LightKind::dome: return kUniformSpherePdf;
  }
  return 0;
}

Vec3 light_radiance(const LightInstance &l, Vec3 wi, float dist) {
  switch (l.kind) {
    case LightKind::rect:
    case LightKind::disk:
    case LightKind::triangle:
      return (l.two_sided || dot(l.n, wi) < 0) ? l.L : Vec3(0);
    case LightKind::distant:
      if (l.delta) return Vec3(0);
      return dot(wi, l.n) >= l.cos_max ? l.L : Vec3(0);
    case LightKind::dome: return l.L;
    case LightKind::sphere:
    case LightKind::cylinder: return l.L;  // intersect only reports outside hits
  }
  (void)dist;
  return Vec3(0);
}

bool intersect_light(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t) {
  switch (l.kind) {
    case LightKind::sphere: return !l.delta && intersect_sphere(l, o, d, tmin, tmax, t);
    case LightKind::rect: return intersect_rect(l, o, d, tmin, tmax, t);
    case LightKind::disk: return intersect_disk(l, o, d, tmin, tmax, t);
    case LightKind::cylinder: return !l.delta && intersect_cylinder(l, o, d, tmin, tmax, t);
    default: return false;
  }
}

float light_power(const LightInstance &l, float scene_radius) {
  const float y = luminance(l.L);
  const float disk_area = kPi * scene_radius * scene_radius;
  switch (l.kind) {
    case LightKind::sphere:
      return l.delta ? 4 * kPi * y : kPi * y * l.area;
    case LightKind::cylinder:
      // A line of intensity k sin(theta) per unit length radiates k pi^2 per unit length.
      if (l.delta) return y * kPi * kPi * 2 * length(l.u);
      return kPi * y * l.area;
    case LightKind::rect:
    case LightKind::disk:
    case LightKind::triangle: return kPi * y * l.area * (l.two_sided ? 2 : 1);
    case LightKind::distant:
      return y * (l.delta ? 1.0f : kPi * (1 - l.cos_max * l.cos_max)) * disk_area;
    case LightKind::dome: return 4 * kPi * kPi * y * scene_radius * scene_radius;
  }
  return 0;
}

void light_bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi) {
  switch (l.kind) {
    case LightKind::sphere:
      *lo = l.p0 - Vec3(l.radius);
      *hi = l.p0 + Vec3(l.radius);
      return;
    case LightKind::rect:
    case LightKind::disk: {
      Vec3 e(std::fabs(l.u.x) + std::fabs(l.v.x), std::fabs(l.u.y) + std::fabs(l.v.y),
             std::fabs(l.u.z) + std::fabs(l.v.z));
      *lo = l.p0 - e;
      *hi = l.p0 + e;
      return;
    }
    case LightKind::cylinder: {
      Vec3 e = Vec3(std::fabs(l.u.x), std::fabs(l.u.y), std::fabs(l.u.z)) + Vec3(l.radius);
      *lo = l.p0 - e;
      *hi = l.p0 + e;
      return;
    }
    default:
      *lo = Vec3(0);
      *hi = Vec3(0);
  }
}

}  // namespace tessera
