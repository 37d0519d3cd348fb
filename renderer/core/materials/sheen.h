// The fuzz lobe: Estevez and Kulla's "Charlie" sheen distribution (2017) with Neubelt and
// Pettineo's visibility term (reciprocal), sampled cosine-weighted; its directional albedo
// is tabulated (sheen.cpp) for the OpenPBR fuzz layer's albedo scaling. (OpenPBR's
// reference is Zeltner et al.'s LTC sheen; docs/materials.md says what differs.)
#pragma once

#include <algorithm>
#include <cmath>

#include "math/vec.h"

namespace tessera {

// The distribution's roughness, as fuzz_roughness maps to it (kept off 0: the lobe's
// exponent is 1 / r).
inline float sheen_r(float fuzz_roughness) { return std::clamp(fuzz_roughness, 0.07f, 1.0f); }

// f cos(theta_i) / colour, local directions on the same side (wo.z, wi.z > 0).
inline float sheen_f_cos(float r, Vec3 wo, Vec3 wi) {
  const Vec3 h = normalize(wo + wi);
  const float inv = 1 / r;
  const float sin2 = std::max(0.0f, 1 - h.z * h.z);
  const float d = (2 + inv) * std::pow(sin2, 0.5f * inv) / (2 * kPi);
  const float v = 1 / (4 * (wi.z + wo.z - wi.z * wo.z));
  return d * v * wi.z;
}

// Directional albedo at cos(theta_o) = mu of the lobe for `fuzz_roughness` (before sheen_r).
float sheen_albedo(float mu, float fuzz_roughness);
// 1 / max(1, the lobe's largest albedo over mu): Charlie with Neubelt's visibility reflects
// more than it receives at grazing angles when smooth (1.32 at fuzz_roughness 0.07); this
// constant scale, the same for wo and wi, keeps the lobe reciprocal and without gain.
float sheen_normalization(float fuzz_roughness);

}  // namespace tessera
