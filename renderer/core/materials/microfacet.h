// Isotropic GGX (Trowbridge-Reitz) microfacet distribution with height-correlated Smith
// masking-shadowing and visible-normal sampling. Directions are in the local shading
// frame (normal = +z). Written once over a math policy (math/math_policy.h): GGX serves
// one shading point, the ggx_* templates the path stream's lanes, with the same bits.
#pragma once

#include <cmath>

#include "math/math_policy.h"
#include "math/polynomial_trig.h"
#include "math/vec.h"

namespace tessera {

// D(h) for roughness alpha.
template <class M>
inline typename M::F ggx_D(typename M::F alpha, typename M::V h) {
  using F = typename M::F;
  const F cos2 = h.z * h.z;
  const F a2 = alpha * alpha;
  const F denom = cos2 * (a2 - 1.0f) + 1.0f;
  return M::select(cos2 <= 0, F{}, a2 / (kPi * denom * denom));
}
// Smith's Lambda(w).
template <class M>
inline typename M::F ggx_lambda(typename M::F alpha, typename M::V w) {
  using F = typename M::F;
  const F cos2 = w.z * w.z;
  const F tan2 = M::max(F{}, 1.0f - cos2) / cos2;
  return M::select(cos2 <= 0, F{} + 1e30f, (M::sqrt(1.0f + alpha * alpha * tan2) - 1.0f) / 2.0f);
}
template <class M>
inline typename M::F ggx_G1(typename M::F alpha, typename M::V w) {
  return 1.0f / (1.0f + ggx_lambda<M>(alpha, w));
}
template <class M>
inline typename M::F ggx_G2(typename M::F alpha, typename M::V wo, typename M::V wi) {
  return 1.0f / (1.0f + ggx_lambda<M>(alpha, wo) + ggx_lambda<M>(alpha, wi));
}
// Density of visible normals seen from w: G1(w) max(0, w.h) D(h) / |w.z|.
template <class M>
inline typename M::F ggx_visible_normal_pdf(typename M::F alpha, typename M::V w, typename M::V h) {
  using F = typename M::F;
  const F cos_o = M::abs(w.z);
  const F p = ggx_G1<M>(alpha, w) * M::max(F{}, M::dot(w, h)) * ggx_D<M>(alpha, h) / cos_o;
  return M::select(cos_o == 0, F{}, p);
}
// Visible normal sampling by spherical caps (Dupuy & Benyoub 2023). `w` must have
// w.z >= 0; returns a microfacet normal with h.z > 0. The angle's sine and cosine are
// polynomials (math/polynomial_trig.h), the same bits on one value and on the lanes.
template <class M>
inline typename M::V ggx_sample_visible_normal(typename M::F alpha, typename M::V w, typename M::F ux,
                                               typename M::F uy) {
  using F = typename M::F;
  using V = typename M::V;
  V ws{w.x * alpha, w.y * alpha, w.z};
  ws = ws / M::sqrt(M::dot(ws, ws));
  const F phi = (2.0f * kPi) * ux;
  const F z = (1.0f - uy) * (1.0f + ws.z) - ws.z;
  const F sin_t = M::sqrt(M::max(F{}, 1.0f - z * z));
  F s, c;
  sincos_nonnegative<M>(phi, &s, &c);
  const V hs{sin_t * c + ws.x, sin_t * s + ws.y, z + ws.z};
  const V h{hs.x * alpha, hs.y * alpha, M::max(F{} + 1e-9f, hs.z)};
  return h / M::sqrt(M::dot(h, h));
}

struct GGX {
  float alpha;

  // Below this the lobe is treated as a perfect mirror/refractor (a delta lobe).
  static constexpr float kSmoothAlpha = 1e-3f;
  bool effectively_smooth() const { return alpha < kSmoothAlpha; }

  float D(Vec3 h) const { return ggx_D<ScalarMath>(alpha, h); }
  float lambda(Vec3 w) const { return ggx_lambda<ScalarMath>(alpha, w); }
  float G1(Vec3 w) const { return ggx_G1<ScalarMath>(alpha, w); }
  float G2(Vec3 wo, Vec3 wi) const { return ggx_G2<ScalarMath>(alpha, wo, wi); }
  float visible_normal_pdf(Vec3 w, Vec3 h) const { return ggx_visible_normal_pdf<ScalarMath>(alpha, w, h); }
  Vec3 sample_visible_normal(Vec3 w, Vec2 u) const {
    return ggx_sample_visible_normal<ScalarMath>(alpha, w, u.x, u.y);
  }
};

// UsdPreviewSurface roughness is perceptual: alpha = roughness^2.
inline float roughness_to_alpha(float roughness) { return std::max(1e-4f, sqr(clamp01(roughness))); }

}  // namespace tessera
