// UsdLux DistantLight: light arriving from the light's +Z axis (it shines along -Z)
// within a cone of angular diameter `angle`. Unnormalised, `radiance` is the radiance of
// the disk; normalised, it is the illuminance at normal incidence (radiance is divided
// by pi sin^2(angle/2)). angle = 0 is a delta light whose irradiance is `radiance`.
#include <cmath>

#include "lights/distant.h"
#include "lights/light.h"
#include "sampling/warp.h"

namespace tessera {

bool DistantLight::prepare(const Light &a, const Transform &xf, LightInstance *l) {
  l->n = normalize(xf.vector(Vec3(0, 0, 1)));
  float half = 0.5f * std::fmin(std::fmax(a.angle, 0.0f), 359.99f) * kPi / 180;
  if (half < 1e-6f) {
    l->delta = true;
    l->cos_max = 1;
    l->L = a.radiance;
    return true;
  }
  l->cos_max = std::cos(half);
  float sin_half = std::sin(half);
  // 2 pi (1 - cos) = 4 pi sin^2(half/2): no cancellation for the sun's 0.27 degrees.
  l->solid_angle = 4 * kPi * sqr(std::sin(half / 2));
  // Irradiance at normal incidence of a uniform cone is L pi sin^2(half) (for half <= 90deg).
  float projected = kPi * sqr(half < kPi / 2 ? sin_half : 1.0f);
  l->L = a.normalize ? a.radiance / projected : a.radiance;
  return true;
}

bool DistantLight::sample(const LightInstance &l, Vec3, Vec2 u, LightSample *out) {
  const LightSampleOf<ScalarMath> s =
      sample_distant_light<ScalarMath>({l.n, l.cos_max, l.solid_angle, l.delta}, l.L, u.x, u.y, true);
  return to_light_sample(s, out);
}

float DistantLight::pdf(const LightInstance &l, Vec3, Vec3 wi, float) {
  return dot(wi, l.n) >= l.cos_max ? 1 / l.solid_angle : 0;
}

Vec3 DistantLight::radiance(const LightInstance &l, Vec3, Vec3 wi, float) {
  if (l.delta) return Vec3(0);
  return dot(wi, l.n) >= l.cos_max ? l.L : Vec3(0);
}

// At infinity: rays reach it by missing everything else (Scene::infinite_lights).
bool DistantLight::intersect(const LightInstance &, Vec3, Vec3, float, float, float *) { return false; }

// The power through the scene's bounding disk.
float DistantLight::power(const LightInstance &l, float scene_radius) {
  const float y = luminance(l.L);
  const float disk_area = kPi * scene_radius * scene_radius;
  return y * (l.delta ? 1.0f : kPi * (1 - l.cos_max * l.cos_max)) * disk_area;
}

void DistantLight::bounds(const LightInstance &, Vec3 *lo, Vec3 *hi) { *lo = *hi = Vec3(0); }

}  // namespace tessera
