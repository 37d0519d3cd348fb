// A Fresnel reflectance given at kNodes cosines and linear between them in sqrt(cos)
// (nodes at c_k = (k / (kNodes - 1))^2: dense at grazing, where Fresnel rises fast), and
// the directional albedo of GGX under it. Such a Fresnel is a sum of hat functions,
// F(c) = sum_k F_k hat_k(c), so the albedo is the same sum of the albedos of GGX under
// each hat, tabulated once (as ggx_albedo.h's tables for Schlick's two terms): a lobe
// whose Fresnel is only known numerically (thin film, materials/thin_film.h) then
// reflects exactly the energy its layering accounts for.
#pragma once

#include "math/vec.h"

namespace tessera {

struct PiecewiseFresnel {
  static constexpr int kNodes = 16;
  Vec3 node[kNodes];  // F at c = (k / (kNodes - 1))^2, per RGB channel

  static float node_cosine(int k) { return sqr(float(k) / (kNodes - 1)); }
  Vec3 at(float cos_theta) const {
    const float f = std::sqrt(clamp01(cos_theta)) * float(kNodes - 1);
    const int i = std::min(kNodes - 2, int(f));
    const float t = f - float(i);
    return node[i] * (1 - t) + node[i + 1] * t;
  }
  // The cosine-weighted hemispherical average, 2 * integral of F(c) c dc (exact for the
  // piecewise F, to float rounding): what a smooth mirror with this Fresnel reflects of
  // diffuse light.
  Vec3 average() const;
};

// GGX's directional albedo at cos(theta_o) = mu and roughness alpha (isotropic; the
// roughness rows of ggx_albedo.h, cosines at end points), under Fresnel f; and its
// cosine-weighted average.
Vec3 ggx_albedo(const PiecewiseFresnel &f, float mu, float alpha);
Vec3 ggx_average_albedo(const PiecewiseFresnel &f, float alpha);

}  // namespace tessera
