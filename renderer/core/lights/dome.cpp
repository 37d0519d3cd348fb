// UsdLux DomeLight with a constant colour: uniform radiance from every direction,
// sampled uniformly over the sphere.
#include <cmath>

#include "lights/light.h"
#include "sampling/warp.h"

namespace tessera {

bool DomeLight::prepare(const Light &a, const Transform &, LightInstance *l) {
  l->L = a.radiance;
  return true;
}

bool DomeLight::sample(const LightInstance &l, Vec3, Vec2 u, LightSample *out) {
  out->wi = sample_uniform_sphere(u);
  out->dist = kInf;
  out->Li = l.L;
  out->pdf = kUniformSpherePdf;
  out->delta = false;
  return true;
}

float DomeLight::pdf(const LightInstance &, Vec3, Vec3, float) { return kUniformSpherePdf; }

Vec3 DomeLight::radiance(const LightInstance &l, Vec3, float) { return l.L; }

// At infinity: rays reach it by missing everything else (Scene::infinite_lights).
bool DomeLight::intersect(const LightInstance &, Vec3, Vec3, float, float, float *) { return false; }

// The power through a sphere of the scene's radius.
float DomeLight::power(const LightInstance &l, float scene_radius) {
  return 4 * kPi * kPi * luminance(l.L) * scene_radius * scene_radius;
}

void DomeLight::bounds(const LightInstance &, Vec3 *lo, Vec3 *hi) { *lo = *hi = Vec3(0); }

}  // namespace tessera
