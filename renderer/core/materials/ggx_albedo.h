// Directional albedo of the GGX specular lobe with Schlick Fresnel, tabulated once.
// Schlick's F is linear in F0 (F = F0 (1 - w) + w), so the albedo splits into
// E(mu, alpha, F0) = F0 * scale(mu, alpha) + bias(mu, alpha). The layered BSDF gives the
// diffuse lobe exactly the energy the specular lobe does not reflect (Kelemen and
// Szirmay-Kalos 2001 style coupling), which makes a white Lambert-under-GGX surface pass
// a white furnace.
#pragma once

#include "math/vec.h"

namespace tessera {

struct GgxAlbedo {
  float scale, bias;
  float at(float f0) const { return f0 * scale + bias; }
  Vec3 at(Vec3 f0) const { return f0 * scale + Vec3(bias); }
};

// Albedo at cos(theta_o) = mu for GGX roughness alpha.
GgxAlbedo ggx_albedo(float mu, float alpha);
// Cosine-weighted hemispherical average: 2 * integral of E(mu) mu dmu.
GgxAlbedo ggx_average_albedo(float alpha);

}  // namespace tessera
