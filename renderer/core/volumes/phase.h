// Henyey-Greenstein phase function. Directions point away from the scattering point:
// cos_theta is between the outgoing direction wo (towards the previous vertex) and wi.
#pragma once

#include <cmath>

#include "math/vec.h"

namespace tessera {

inline float henyey_greenstein(float cos_theta, float g) {
  float denom = 1 + g * g + 2 * g * cos_theta;
  return (1 - g * g) / (4 * kPi * denom * safe_sqrt(denom));
}

// Samples wi given wo (both unit, pointing away); returns the pdf (= the phase value).
inline Vec3 sample_henyey_greenstein(Vec3 wo, float g, Vec2 u, float *pdf) {
  float cos_theta;
  if (std::fabs(g) < 1e-3f) {
    cos_theta = 1 - 2 * u.x;
  } else {
    float s = (1 - g * g) / (1 + g - 2 * g * u.x);
    cos_theta = -(1 + g * g - s * s) / (2 * g);  // inverse CDF of HG in cos_theta
  }
  cos_theta = std::clamp(cos_theta, -1.0f, 1.0f);
  float sin_theta = safe_sqrt(1 - cos_theta * cos_theta);
  float phi = 2 * kPi * u.y;
  // cos_theta is measured from wo (pbrt-v4's convention): g > 0 puts it near -1, so wi
  // continues roughly along the incoming ray (forward scattering).
  Frame f = Frame::from_normal(wo);
  Vec3 wi = f.to_world(Vec3(sin_theta * std::cos(phi), sin_theta * std::sin(phi), cos_theta));
  *pdf = henyey_greenstein(cos_theta, g);
  return wi;
}

}  // namespace tessera
