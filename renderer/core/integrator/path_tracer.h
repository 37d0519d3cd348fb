// Unidirectional path tracing with next-event estimation, multiple importance sampling
// (power heuristic) between light and BSDF sampling, and Russian roulette.
#pragma once

#include "camera/camera.h"
#include "film/film.h"
#include "geometry/scene.h"
#include "sampling/sobol.h"

namespace tessera {

struct IntegratorSettings {
  // Scattering events allowed: 0 shows emitters only, 1 is direct lighting. Mitsuba's
  // max_depth counts the emitter vertex too, so it equals this + 1.
  int max_depth = 8;
  int roulette_depth = 3;  // first bounce at which Russian roulette may end a path
  // Largest channel value one indirect contribution may add (0: no clamp). Biased, as in
  // Cycles' "clamp indirect" or Arnold's sample clamp: it trades caustic fireflies for
  // a little lost energy.
  float clamp_indirect = 0;
};

// `camera_hit`, when given, is what the camera ray hits (traced in a packet beforehand).
PathSample trace_path(const Scene &scene, const CameraModel &camera, Ray ray, const Sampler &sampler,
                      const IntegratorSettings &settings, const Hit *camera_hit = nullptr);

// Sampler dimensions: 0 pixel filter, 1 lens, then kDimensionsPerBounce per bounce: +1
// light choice and position (one 2D draw), +2 lobe choice, +3 BSDF or phase direction,
// +4 roulette; +0 and +5 are spare.
constexpr uint32_t kFirstPathDimension = 2;
constexpr uint32_t kDimensionsPerBounce = 6;

}  // namespace tessera
