// Fresnel reflectance: Schlick's approximation (as UsdPreviewSurface specifies for its
// specular lobes) and the exact dielectric form (for refraction).
#pragma once

#include <cmath>

#include "math/vec.h"

namespace tessera {

inline float schlick_weight(float cos_theta) {
  float m = clamp01(1 - cos_theta);
  float m2 = m * m;
  return m2 * m2 * m;
}
inline Vec3 fresnel_schlick(Vec3 f0, float cos_theta) {
  return f0 + (Vec3(1) - f0) * schlick_weight(cos_theta);
}
inline float fresnel_schlick(float f0, float cos_theta) {
  return f0 + (1 - f0) * schlick_weight(cos_theta);
}
// Normal-incidence reflectance of an interface with relative index of refraction `ior`.
inline float f0_from_ior(float ior) { return sqr((ior - 1) / (ior + 1)); }

// Unpolarised reflectance of a smooth dielectric; `eta` = n_transmitted / n_incident for
// light arriving with cos_theta_i > 0. Handles total internal reflection.
inline float fresnel_dielectric(float cos_theta_i, float eta) {
  cos_theta_i = std::clamp(cos_theta_i, -1.0f, 1.0f);
  if (cos_theta_i < 0) {
    eta = 1 / eta;
    cos_theta_i = -cos_theta_i;
  }
  float sin2_t = (1 - sqr(cos_theta_i)) / sqr(eta);
  if (sin2_t >= 1) return 1;
  float cos_t = safe_sqrt(1 - sin2_t);
  float r_parl = (eta * cos_theta_i - cos_t) / (eta * cos_theta_i + cos_t);
  float r_perp = (cos_theta_i - eta * cos_t) / (cos_theta_i + eta * cos_t);
  return (sqr(r_parl) + sqr(r_perp)) / 2;
}

// Refracts `wi` (pointing away from the surface) about normal `n` on wi's side;
// eta = n_t / n_i. Returns false on total internal reflection.
inline bool refract(Vec3 wi, Vec3 n, float eta, Vec3 *wt) {
  float cos_i = dot(n, wi);
  float sin2_i = std::max(0.0f, 1 - sqr(cos_i));
  float sin2_t = sin2_i / sqr(eta);
  if (sin2_t >= 1) return false;
  float cos_t = safe_sqrt(1 - sin2_t);
  *wt = -wi / eta + n * (cos_i / eta - cos_t);
  return true;
}

inline Vec3 reflect(Vec3 wo, Vec3 n) { return -wo + n * (2 * dot(wo, n)); }

}  // namespace tessera
