// The light interface over every kind: each query goes to the kind's own file.
#include "lights/light.h"

namespace tessera {

namespace {

// Calls f with a value of the kind's type (SphereLight{}, ...), whose static functions
// answer for that kind.
template <class F>
decltype(auto) dispatch(LightKind kind, F &&f) {
  switch (kind) {
    case LightKind::sphere: return f(SphereLight{});
    case LightKind::rect: return f(RectLight{});
    case LightKind::disk: return f(DiskLight{});
    case LightKind::cylinder: return f(CylinderLight{});
    case LightKind::distant: return f(DistantLight{});
    case LightKind::dome: return f(DomeLight{});
    case LightKind::triangle: break;
  }
  return f(TriangleLight{});
}

}  // namespace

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
  l.texture = a.texture.get();
  bool ok = false;
  switch (a.kind) {
    case LightKind::sphere: ok = SphereLight::prepare(a, xf, &l); break;
    case LightKind::rect: ok = RectLight::prepare(a, xf, &l); break;
    case LightKind::disk: ok = DiskLight::prepare(a, xf, &l); break;
    case LightKind::cylinder: ok = CylinderLight::prepare(a, xf, &l); break;
    case LightKind::distant: ok = DistantLight::prepare(a, xf, &l); break;
    case LightKind::dome: ok = DomeLight::prepare(a, xf, &l); break;
    case LightKind::triangle: ok = false; break;  // built from emissive meshes, not authored
  }
  if (!ok || is_black(l.L) || !is_finite(l.L)) return false;
  *out = l;
  return true;
}

bool sample_light(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  return dispatch(l.kind, [&](auto kind) { return decltype(kind)::sample(l, p, u, out); });
}

float light_pdf(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  if (l.delta) return 0;  // no direction but the one sampled reaches a delta light
  return dispatch(l.kind, [&](auto kind) { return decltype(kind)::pdf(l, p, wi, dist); });
}

Vec3 light_radiance(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  return dispatch(l.kind, [&](auto kind) { return decltype(kind)::radiance(l, p, wi, dist); });
}

bool intersect_light(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t) {
  return dispatch(l.kind, [&](auto kind) { return decltype(kind)::intersect(l, o, d, tmin, tmax, t); });
}

float light_power(const LightInstance &l, float scene_radius) {
  return dispatch(l.kind, [&](auto kind) { return decltype(kind)::power(l, scene_radius); });
}

void light_bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi) {
  dispatch(l.kind, [&](auto kind) { decltype(kind)::bounds(l, lo, hi); });
}

}  // namespace tessera
