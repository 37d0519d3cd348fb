// UsdLux DomeLight: the environment at infinity. With a constant colour, uniform radiance
// from every direction, sampled uniformly over the sphere. With a texture, a lat-long
// map (lights/light_texture.h: the orientation UsdLux documents, in the dome's frame,
// which is its transform's rotation) importance-sampled from the map's luminance times
// sin(theta), a 2-D piecewise-constant distribution; MIS against the BSDF happens in
// the integrator as for any light.
#include <cmath>

#include "lights/light.h"
#include "sampling/warp.h"

namespace tessera {

namespace {

// d in the dome's frame.
Vec3 to_dome(const LightInstance &l, Vec3 d) { return Vec3(dot(d, l.u), dot(d, l.v), dot(d, l.n)); }

}  // namespace

bool DomeLight::prepare(const Light &a, const Transform &xf, LightInstance *l) {
  l->L = a.radiance;
  // The rotation of the transform (a dome is at infinity: translation and scale do not
  // move it); a mirroring transform mirrors the map.
  Vec3 x = xf.vector(Vec3(1, 0, 0)), y = xf.vector(Vec3(0, 1, 0));
  if (length_squared(x) > 0 && length_squared(cross(x, y)) > 0) {
    x = normalize(x);
    y = normalize(y - x * dot(y, x));
    l->u = x;
    l->v = y;
    l->n = cross(x, y) * (xf.det < 0 ? -1.0f : 1.0f);
  } else {
    l->u = Vec3(1, 0, 0);
    l->v = Vec3(0, 1, 0);
    l->n = Vec3(0, 0, 1);
  }
  if (l->texture && !(luminance(l->texture->mean_latlong()) > 0)) return false;  // a black map
  return true;
}

bool DomeLight::sample(const LightInstance &l, Vec3, Vec2 u, LightSample *out) {
  out->dist = kInf;
  out->delta = false;
  if (!l.texture) {
    out->wi = sample_uniform_sphere(u);
    out->Li = l.L;
    out->pdf = kUniformSpherePdf;
    return true;
  }
  float pdf_st, sin_theta;
  const Vec2 st = l.texture->latlong_distribution().sample(u, &pdf_st);
  const Vec3 d = latlong_direction(st.x, st.y, &sin_theta);
  if (!(sin_theta > 0) || !(pdf_st > 0)) return false;
  out->wi = normalize(l.u * d.x + l.v * d.y + l.n * d.z);
  out->Li = l.L * l.texture->lookup(st.x, st.y, true);
  // d(solid angle) = sin(theta) dtheta dphi = 2 pi^2 sin(theta) ds dt.
  out->pdf = pdf_st / (2 * kPi * kPi * sin_theta);
  return true;
}

float DomeLight::pdf(const LightInstance &l, Vec3, Vec3 wi, float) {
  if (!l.texture) return kUniformSpherePdf;
  const Vec3 d = to_dome(l, wi);
  const float sin_theta = std::sqrt(d.x * d.x + d.z * d.z);
  if (!(sin_theta > 0)) return 0;
  return l.texture->latlong_distribution().pdf(latlong_coordinates(d)) / (2 * kPi * kPi * sin_theta);
}

Vec3 DomeLight::radiance(const LightInstance &l, Vec3, Vec3 wi, float) {
  if (!l.texture) return l.L;
  const Vec2 st = latlong_coordinates(to_dome(l, wi));
  return l.L * l.texture->lookup(st.x, st.y, true);
}

// At infinity: rays reach it by missing everything else (Scene::infinite_lights).
bool DomeLight::intersect(const LightInstance &, Vec3, Vec3, float, float, float *) { return false; }

// The power through a sphere of the scene's radius (the map's mean over the sphere).
float DomeLight::power(const LightInstance &l, float scene_radius) {
  const Vec3 L = l.texture ? l.L * l.texture->mean_latlong() : l.L;
  return 4 * kPi * kPi * luminance(L) * scene_radius * scene_radius;
}

void DomeLight::bounds(const LightInstance &, Vec3 *lo, Vec3 *hi) { *lo = *hi = Vec3(0); }

}  // namespace tessera
