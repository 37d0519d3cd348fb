// Mappings from the unit square to directions and points, each with its density.
#pragma once

#include <cmath>

#include "math/polynomial_trig.h"
#include "math/vec.h"

namespace tessera {

// Shirley-Chiu concentric map: low distortion, keeps stratification.
inline Vec2 sample_concentric_disk(Vec2 u) {
  float ox = 2 * u.x - 1, oy = 2 * u.y - 1;
  if (ox == 0 && oy == 0) return {0, 0};
  // theta is pi/4 * (oy/ox) in the left and right wedges, pi/2 - pi/4 * (ox/oy) in the
  // top and bottom ones: either way a quarter-turn angle a, with cos/sin swapped for the
  // second (cos(pi/2 - a) = sin a).
  float s, c;
  if (std::fabs(ox) > std::fabs(oy)) {
    sincos_quarter_turn((kPi / 4) * (oy / ox), &s, &c);
    return {ox * c, ox * s};
  }
  sincos_quarter_turn((kPi / 4) * (ox / oy), &s, &c);
  return {oy * s, oy * c};
}

// Malley's method: pdf = cos(theta) / pi.
inline Vec3 sample_cosine_hemisphere(Vec2 u) {
  Vec2 d = sample_concentric_disk(u);
  float z = safe_sqrt(1 - d.x * d.x - d.y * d.y);
  return {d.x, d.y, z};
}
inline float cosine_hemisphere_pdf(float cos_theta) { return std::max(0.0f, cos_theta) * kInvPi; }

inline Vec3 sample_uniform_sphere(Vec2 u) {
  float z = 1 - 2 * u.x;
  float r = safe_sqrt(1 - z * z);
  float phi = 2 * kPi * u.y;
  return {r * std::cos(phi), r * std::sin(phi), z};
}
constexpr float kUniformSpherePdf = 1.0f / (4.0f * kPi);

// Uniform over the cone of directions within acos(cos_max) of +z.
inline Vec3 sample_uniform_cone(Vec2 u, float cos_max) {
  float cos_t = (1 - u.x) + u.x * cos_max;
  float sin_t = safe_sqrt(1 - cos_t * cos_t);
  float phi = 2 * kPi * u.y;
  return {sin_t * std::cos(phi), sin_t * std::sin(phi), cos_t};
}
// 2*pi*(1 - cos_max) computed without cancellation for tiny cones via the half-angle form.
inline float cone_solid_angle(float cos_max, float sin2_half = -1) {
  if (sin2_half >= 0) return 4 * kPi * sin2_half;
  return 2 * kPi * (1 - cos_max);
}

// Barycentrics uniform over a triangle (Heitz 2019, "A Low-Distortion Map Between
// Triangle and Square").
inline Vec2 sample_uniform_triangle(Vec2 u) {
  float b0, b1;
  if (u.x < u.y) {
    b0 = u.x / 2;
    b1 = u.y - b0;
  } else {
    b1 = u.y / 2;
    b0 = u.x - b1;
  }
  return {b0, b1};
}

inline float power_heuristic(float f_pdf, float g_pdf) {
  float f = f_pdf * f_pdf, g = g_pdf * g_pdf;
  if (std::isinf(f)) return 1;
  return f + g > 0 ? f / (f + g) : 0;
}

}  // namespace tessera
