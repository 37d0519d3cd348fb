// Mappings from the unit square to directions and points, each with its density.
#pragma once

#include <cmath>

#include "math/polynomial_trig.h"
#include "math/vec.h"

namespace tessera {

// Shirley-Chiu concentric map: low distortion, keeps stratification. Over a math policy
// (math/math_policy.h), as the path stream samples its lanes' Lambert lobes with it.
template <class M>
inline void sample_concentric_disk(typename M::F ux, typename M::F uy, typename M::F *dx, typename M::F *dy) {
  using F = typename M::F;
  const F ox = 2.0f * ux - 1.0f, oy = 2.0f * uy - 1.0f;
  // theta is pi/4 * (oy/ox) in the left and right wedges, pi/2 - pi/4 * (ox/oy) in the
  // top and bottom ones: either way a quarter-turn angle a, with cos/sin swapped for the
  // second (cos(pi/2 - a) = sin a).
  const auto wide = M::abs(ox) > M::abs(oy);
  const F num = M::select(wide, oy, ox), den = M::select(wide, ox, oy);
  F s, c;
  sincos_quarter_turn((kPi / 4) * (num / den), &s, &c);
  const auto centre = (ox == 0) & (oy == 0);  // where num / den is 0 / 0
  *dx = M::select(centre, F{}, M::select(wide, den * c, den * s));
  *dy = M::select(centre, F{}, M::select(wide, den * s, den * c));
}
inline Vec2 sample_concentric_disk(Vec2 u) {
  Vec2 d;
  sample_concentric_disk<ScalarMath>(u.x, u.y, &d.x, &d.y);
  return d;
}

// Malley's method: pdf = cos(theta) / pi.
template <class M>
inline typename M::V sample_cosine_hemisphere(typename M::F ux, typename M::F uy) {
  typename M::F dx, dy;
  sample_concentric_disk<M>(ux, uy, &dx, &dy);
  return {dx, dy, M::sqrt(M::max(typename M::F{}, 1.0f - dx * dx - dy * dy))};
}
inline Vec3 sample_cosine_hemisphere(Vec2 u) { return sample_cosine_hemisphere<ScalarMath>(u.x, u.y); }
inline float cosine_hemisphere_pdf(float cos_theta) { return std::max(0.0f, cos_theta) * kInvPi; }

// Uniform over the sphere; sin and cos by polynomials (math/polynomial_trig.h), so the
// path stream's lanes draw the bits one path at a time does.
template <class M>
inline typename M::V sample_uniform_sphere(typename M::F ux, typename M::F uy) {
  using F = typename M::F;
  const F z = 1.0f - 2.0f * ux;
  const F r = M::sqrt(M::max(F{}, 1.0f - z * z));
  F s, c;
  sincos_nonnegative<M>(uy * (2.0f * kPi), &s, &c);
  return {r * c, r * s, z};
}
inline Vec3 sample_uniform_sphere(Vec2 u) { return sample_uniform_sphere<ScalarMath>(u.x, u.y); }
constexpr float kUniformSpherePdf = 1.0f / (4.0f * kPi);

// Uniform over the cone of directions within acos(cos_max) of +z.
template <class M>
inline typename M::V sample_uniform_cone(typename M::F ux, typename M::F uy, typename M::F cos_max) {
  using F = typename M::F;
  const F cos_t = (1.0f - ux) + ux * cos_max;
  const F sin_t = M::sqrt(M::max(F{}, 1.0f - cos_t * cos_t));
  F s, c;
  sincos_nonnegative<M>(uy * (2.0f * kPi), &s, &c);
  return {sin_t * c, sin_t * s, cos_t};
}
inline Vec3 sample_uniform_cone(Vec2 u, float cos_max) { return sample_uniform_cone<ScalarMath>(u.x, u.y, cos_max); }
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

// Veach's power heuristic (beta = 2), over a math policy. An infinite density (a delta
// sampled by one strategy) takes all the weight.
template <class M>
inline typename M::F power_heuristic(typename M::F f_pdf, typename M::F g_pdf) {
  using F = typename M::F;
  const F f = f_pdf * f_pdf, g = g_pdf * g_pdf;
  return M::select(M::abs(f) == kInf, F{} + 1.0f, M::select(f + g > 0, f / (f + g), F{}));
}
inline float power_heuristic(float f_pdf, float g_pdf) { return power_heuristic<ScalarMath>(f_pdf, g_pdf); }

}  // namespace tessera
