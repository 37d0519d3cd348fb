// Null-scattering estimators through every volume a ray crosses (their media add up):
// free-flight sampling by spectral tracking (Kutz et al. 2017: delta tracking whose
// collision probabilities follow the path's RGB throughput, unbiased for chromatic
// media), transmittance by ratio tracking with Russian roulette. Both walk the
// piecewise-constant majorants from the volumes' block DDAs.
#pragma once

#include <vector>

#include "math/vec.h"
#include "sampling/rng.h"
#include "volumes/volume.h"

namespace tessera {

struct MediumEvent {
  enum Kind : uint8_t { none, scatter, absorb } kind = none;
  float t = 0;
  Vec3 p;
  Vec3 weight{1};       // multiplies the path throughput (none and scatter)
  float anisotropy = 0; // of the volume that scattered
};

struct VolumeSet {
  const std::vector<VolumeInstance> *volumes;
  const BlackbodyTable *blackbody;
  bool empty() const { return volumes->empty(); }
};

// First real collision in (tmin, tmax) along the unit-direction ray. Emission met on the
// way is added to *emitted (already weighted by the tracking weight, not by the path's).
MediumEvent sample_free_flight(const VolumeSet &set, Vec3 o, Vec3 d, float tmin, float tmax, Rng &rng,
                               Vec3 *emitted);

// Unbiased estimate of the transmittance over (tmin, tmax).
Vec3 transmittance(const VolumeSet &set, Vec3 o, Vec3 d, float tmin, float tmax, Rng &rng);

}  // namespace tessera
