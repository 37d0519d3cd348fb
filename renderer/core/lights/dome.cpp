// UsdLux DomeLight: the environment at infinity. With a constant colour, uniform radiance
// from every direction, sampled uniformly over the sphere. With a texture, a lat-long
// map (lights/light_texture.h: the orientation UsdLux documents, in the dome's frame,
// which is its transform's rotation) importance-sampled from the map's luminance times
// sin(theta), a 2-D piecewise-constant distribution (the arithmetic in lights/dome.h,
// shared with the path stream's lanes); MIS against the BSDF happens in the integrator
// as for any light.
#include <cmath>

#include "lights/dome.h"
#include "lights/light.h"

namespace tessera {

namespace {

DomeOf<ScalarMath> dome(const LightInstance &l) { return {l.u, l.v, l.n, l.L, l.texture}; }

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
  return to_light_sample(sample_dome_light<ScalarMath>(dome(l), u.x, u.y, true), out);
}

float DomeLight::pdf(const LightInstance &l, Vec3, Vec3 wi, float) { return dome_light_pdf<ScalarMath>(dome(l), wi, true); }

Vec3 DomeLight::radiance(const LightInstance &l, Vec3, Vec3 wi, float) {
  return dome_light_radiance<ScalarMath>(dome(l), wi, true);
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
