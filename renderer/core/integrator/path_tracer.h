// Unidirectional path tracing with next-event estimation, multiple importance sampling
// (power heuristic) between light and BSDF sampling, and Russian roulette.
#pragma once

#include "camera/camera.h"
#include "film/film.h"
#include "geometry/scene.h"
#include "sampling/pixel_filter.h"
#include "sampling/rng.h"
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
  // Whether the first surface's data AOVs (depth, normal, position, albedo, ids) are
  // wanted. Without them a first hit records only coverage, which saves the albedo's
  // evaluation and the copies.
  bool surface_aovs = true;
};

// One path between two vertices: everything advance_path() carries from one ray to the
// next. A path is a function of its (pixel, sample) alone, whichever loop drives it.
struct PathState {
  // Inline: the path stream builds one per sample from values it has just written, which
  // an out-of-line call reads back from memory a vector at a time (a store-forwarding
  // stall that showed as 2-3% of a render).
  PathState(const Scene &scene, const Ray &camera_ray, const Sampler &s, RayCone cone)
      : ray(camera_ray),
        cone_width(cone.width),
        cone_spread(cone.spread),
        prev_p(camera_ray.o),
        sampler(s),
        // Volumes' free-flight stream; a scene without volumes never draws from it.
        rng(scene.volumes().empty() ? 0 : s.stream_seed(0x766f6c75U)) {}
  Ray ray;  // the ray to trace next
  float cone_width, cone_spread;  // its ray cone at its origin (integrator/vertex.h)
  Vec3 beta{1};
  // The previous bounce's weights split by lobe, for UsdLux diffuse/specular multipliers
  // on emitters found by BSDF sampling; beta = beta_before * (w_diffuse + w_specular).
  Vec3 beta_before{1}, w_diffuse{0}, w_specular{1};
  Vec3 segment_weight{1};  // tracking weight of the current segment through volumes
  bool delta_bounce = true;
  bool volume_path = false;  // the first scattering event was in a volume
  float bsdf_pdf = 0;
  Vec3 prev_p;
  int depth = 0;  // scattering events so far: the next vertex's bounce
  int passes_through_lights = 0;
  Sampler sampler;
  Rng rng;  // volumes' free-flight stream (never drawn from without volumes)
  PathSample out;
};

// Handles the vertex that `hit` (what st.ray found) makes: emission, next-event
// estimation, the BSDF or phase sample and roulette. Returns false when the path ends;
// otherwise st.ray is the next ray to trace (a camera ray still while st.depth is 0).
bool advance_path(const Scene &scene, const CameraModel &camera, const IntegratorSettings &settings,
                  const Hit &hit, PathState &st);

// Adds contribution v of a path's bounce `bounce` (0: an emitter seen directly) to the
// beauty and to the emission/direct/indirect (and volume) split, clamped past bounce 1.
void record(PathSample &s, int bounce, Vec3 v, bool volume, float clamp_indirect);

// The first surface's data AOVs (depth, normal, position, albedo, ids) and coverage.
void record_first_hit(PathSample &out, const CameraModel &camera, const SurfacePoint &sp, const Instance &inst,
                      Vec3 albedo);
// Coverage alone, where the data AOVs are not wanted (IntegratorSettings::surface_aovs).
inline void record_coverage(PathSample &out) {
  out.hit = true;
  out.alpha = 1;
}

// Sample `sampler`'s camera ray through pixel (px, py): the pixel filter's offset from
// dimension 0, the lens from dimension 1 (left undrawn by a pinhole).
inline Ray generate_camera_ray(const CameraModel &camera, const PixelFilter &filter, const Sampler &sampler, int px,
                               int py) {
  const Vec2 offset = filter.sample(sampler.sample_2d(0));
  const Vec2 u_lens = camera.has_lens() ? sampler.sample_2d(1) : Vec2{0.5f, 0.5f};
  return camera.generate(float(px) + 0.5f + offset.x, float(py) + 0.5f + offset.y, u_lens);
}

// `camera_hit`, when given, is what the camera ray hits (traced in a packet beforehand).
PathSample trace_path(const Scene &scene, const CameraModel &camera, Ray ray, const Sampler &sampler,
                      const IntegratorSettings &settings, const Hit *camera_hit = nullptr);

// Sampler dimensions: 0 pixel filter, 1 lens, then kDimensionsPerBounce per bounce: +1
// light choice and position (one 2D draw), +2 lobe choice, +3 BSDF or phase direction,
// +4 roulette; +0 and +5 are spare.
constexpr uint32_t kFirstPathDimension = 2;
constexpr uint32_t kDimensionsPerBounce = 6;

}  // namespace tessera
