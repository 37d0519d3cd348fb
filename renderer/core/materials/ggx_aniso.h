// Anisotropic GGX (Trowbridge-Reitz) with height-correlated Smith masking-shadowing and
// visible-normal sampling, for the OpenPBR lobes (specular, metal, transmission, coat).
// Local frame: +z the normal, +x the tangent (alpha_x along it). Isotropic when
// alpha_x == alpha_y, where it equals GGX (materials/microfacet.h) term by term.
#pragma once

#include <cmath>

#include "math/vec.h"

namespace tessera {

struct AnisoGGX {
  float ax = 1, ay = 1;

  static constexpr float kSmoothAlpha = 1e-3f;
  bool effectively_smooth() const { return std::max(ax, ay) < kSmoothAlpha; }
  // The isotropic alpha of the same area (for the directional albedo tables).
  float alpha_equivalent() const { return std::sqrt(ax * ay); }

  float D(Vec3 h) const {
    if (h.z <= 0) return 0;
    const float x = h.x / ax, y = h.y / ay;
    const float d = x * x + y * y + h.z * h.z;
    return 1 / (kPi * ax * ay * d * d);
  }
  float lambda(Vec3 w) const {
    const float cos2 = w.z * w.z;
    if (cos2 <= 0) return 1e30f;
    const float t2 = (sqr(ax * w.x) + sqr(ay * w.y)) / cos2;
    return (std::sqrt(1 + t2) - 1) / 2;
  }
  float G1(Vec3 w) const { return 1 / (1 + lambda(w)); }
  float G2(Vec3 wo, Vec3 wi) const { return 1 / (1 + lambda(wo) + lambda(wi)); }

  // Density of visible normals seen from w: G1(w) max(0, w.h) D(h) / |w.z|.
  float visible_normal_pdf(Vec3 w, Vec3 h) const {
    const float cos_o = std::fabs(w.z);
    if (cos_o == 0) return 0;
    return G1(w) * std::max(0.0f, dot(w, h)) * D(h) / cos_o;
  }

  // Spherical-cap VNDF sampling (Dupuy & Benyoub 2023) in the stretched configuration;
  // w.z >= 0, returns h with h.z > 0.
  Vec3 sample_visible_normal(Vec3 w, Vec2 u) const {
    const Vec3 ws = normalize(Vec3(w.x * ax, w.y * ay, w.z));
    const float phi = 2 * kPi * u.x;
    const float z = (1 - u.y) * (1 + ws.z) - ws.z;
    const float sin_t = safe_sqrt(1 - z * z);
    const Vec3 hs = Vec3(sin_t * std::cos(phi), sin_t * std::sin(phi), z) + ws;
    return normalize(Vec3(hs.x * ax, hs.y * ay, std::max(1e-9f, hs.z)));
  }
};

// OpenPBR's roughness and anisotropy to (alpha_x, alpha_y) (the spec's, as MaterialX's
// ND_open_pbr_anisotropy): alpha_x = r^2 sqrt(2 / (1 + (1 - a)^2)), alpha_y = (1 - a) alpha_x.
inline AnisoGGX openpbr_ggx(float roughness, float anisotropy) {
  const float r2 = sqr(clamp01(roughness));
  const float ia = 1 - clamp01(anisotropy);
  const float ax = r2 * std::sqrt(2 / (1 + ia * ia));
  return {std::max(1e-4f, ax), std::max(1e-4f, ia * ax)};
}

}  // namespace tessera
