// Isotropic GGX (Trowbridge-Reitz) microfacet distribution with height-correlated Smith
// masking-shadowing and visible-normal sampling. Directions are in the local shading
// frame (normal = +z).
#pragma once

#include <cmath>

#include "math/vec.h"

namespace tessera {

struct GGX {
  float alpha;

  // Below this the lobe is treated as a perfect mirror/refractor (a delta lobe).
  static constexpr float kSmoothAlpha = 1e-3f;
  bool effectively_smooth() const { return alpha < kSmoothAlpha; }

  float D(Vec3 h) const {
    float cos2 = h.z * h.z;
    if (cos2 <= 0) return 0;
    float a2 = alpha * alpha;
    float denom = cos2 * (a2 - 1) + 1;
    return a2 / (kPi * denom * denom);
  }
  float lambda(Vec3 w) const {
    float cos2 = w.z * w.z;
    if (cos2 <= 0) return 1e30f;
    float tan2 = std::max(0.0f, 1 - cos2) / cos2;
    return (std::sqrt(1 + alpha * alpha * tan2) - 1) / 2;
  }
  float G1(Vec3 w) const { return 1 / (1 + lambda(w)); }
  float G2(Vec3 wo, Vec3 wi) const { return 1 / (1 + lambda(wo) + lambda(wi)); }

  // Density of visible normals seen from w: G1(w) max(0, w.h) D(h) / |w.z|.
  float visible_normal_pdf(Vec3 w, Vec3 h) const {
    float cos_o = std::fabs(w.z);
    if (cos_o == 0) return 0;
    return G1(w) * std::max(0.0f, dot(w, h)) * D(h) / cos_o;
  }

  // Visible normal sampling by spherical caps (Dupuy & Benyoub 2023). `w` must have
  // w.z >= 0; returns a microfacet normal with h.z > 0.
  Vec3 sample_visible_normal(Vec3 w, Vec2 u) const {
    Vec3 ws = normalize(Vec3(w.x * alpha, w.y * alpha, w.z));
    float phi = 2 * kPi * u.x;
    float z = (1 - u.y) * (1 + ws.z) - ws.z;
    float sin_t = safe_sqrt(1 - z * z);
    Vec3 c(sin_t * std::cos(phi), sin_t * std::sin(phi), z);
    Vec3 hs = c + ws;
    return normalize(Vec3(hs.x * alpha, hs.y * alpha, std::max(1e-9f, hs.z)));
  }
};

// UsdPreviewSurface roughness is perceptual: alpha = roughness^2.
inline float roughness_to_alpha(float roughness) { return std::max(1e-4f, sqr(clamp01(roughness))); }

}  // namespace tessera
