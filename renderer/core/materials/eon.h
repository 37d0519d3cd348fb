// Energy-preserving Oren-Nayar (EON; Portsmouth, Kutz and Hill 2024, the OpenPBR spec's
// base diffuse): Fujii's qualitative Oren-Nayar single scattering plus a multiple-
// scattering term from its exact directional albedo, so that a white base keeps all of
// its energy at any roughness. Reciprocal. Roughness 0 is Lambert exactly.
#pragma once

#include <cmath>

#include "math/vec.h"

namespace tessera {

inline constexpr float kEonC1 = 0.5f - 2.0f / (3.0f * kPi);
inline constexpr float kEonC2 = 2.0f / 3.0f - 28.0f / (15.0f * kPi);

// Directional albedo of the FON lobe at cos(theta) = mu (exact, the paper's eq. 13).
inline float eon_fon_albedo(float mu, float r) {
  mu = std::clamp(mu, 1e-6f, 1.0f);
  const float a = 1 / (1 + kEonC1 * r), b = r * a;
  const float s = safe_sqrt(1 - mu * mu);
  const float g = s * (std::acos(mu) - s * mu) + (2.0f / 3.0f) * ((s / mu) * (1 - s * s * s) - s);
  return a + (b / kPi) * g;
}

// f (without the cosine) for local directions on the same side (wo.z, wi.z > 0).
inline Vec3 eon_f(Vec3 rho, float r, Vec3 wo, Vec3 wi) {
  if (r <= 0) return rho * kInvPi;
  const float mu_i = wi.z, mu_o = wo.z;
  const float s = dot(wi, wo) - mu_i * mu_o;
  const float s_over_t = s > 0 ? s / std::max(mu_i, mu_o) : s;
  const float a = 1 / (1 + kEonC1 * r);
  const Vec3 f_ss = rho * (kInvPi * a * (1 + r * s_over_t));
  const float e_o = eon_fon_albedo(mu_o, r), e_i = eon_fon_albedo(mu_i, r);
  const float e_avg = a * (1 + kEonC2 * r);
  const Vec3 rho_ms = rho * rho * e_avg / vmax(Vec3(1e-6f), Vec3(1) - rho * (1 - e_avg));
  constexpr float eps = 1e-7f;
  const Vec3 f_ms =
      rho_ms * (kInvPi * std::max(eps, 1 - e_o) * std::max(eps, 1 - e_i) / std::max(eps, 1 - e_avg));
  return f_ss + f_ms;
}

}  // namespace tessera
