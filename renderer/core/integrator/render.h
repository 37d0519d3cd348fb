// The frame loop: pixels of a window, in parallel tiles (TBB), each pixel's samples drawn
// from the deterministic sampler, filtered by importance sampling.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "geometry/scene.h"

namespace tessera {

struct RenderSettings {
  int width = 640, height = 480;
  int samples = 16;
  int max_depth = 8;
  int roulette_depth = 3;  // first bounce at which Russian roulette may end a path
  float clamp_indirect = 0;  // 0: off (see IntegratorSettings)
  uint32_t seed = 0;
  float frame = 1;
  std::string filter = "gaussian";
  float filter_width = 2;
  int threads = 0;  // 0: all cores
  // Path stream (integrator/path_stream.h) or one path at a time (trace_path): the same
  // pixels either way. -1 picks the faster: the stream where the lanes are 16 wide
  // (AVX-512) and the scene has vertices for them (stream_has_lane_work), one path at a
  // time elsewhere.
  int path_stream = -1;
};

// Whether this build of the core runs the path stream's lanes 16 wide.
constexpr bool kWideLanes =
#ifdef __AVX512F__
    true;
#else
    false;
#endif

struct Window {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // half-open pixel rectangle
  int width() const { return x1 - x0; }
  int height() const { return y1 - y0; }
};

struct RenderResult {
  int width = 0, height = 0;
  std::map<std::string, std::vector<float>> aovs;  // row-major, channels interleaved
  std::map<std::string, int> channels;
  uint64_t nan_count = 0;   // samples dropped for being NaN or infinite
  uint64_t samples = 0;
  double seconds = 0;
};

struct Cancelled : std::runtime_error {
  Cancelled() : std::runtime_error("render cancelled") {}
};

// progress(done_pixels, total_pixels) -> keep going; called from worker threads at most
// every ~100 ms, and once at the end from the calling thread.
using ProgressFn = std::function<bool(uint64_t, uint64_t)>;

RenderResult render(const Scene &scene, const RenderSettings &settings, Window window,
                    const std::vector<std::string> &aovs, const ProgressFn &progress);

}  // namespace tessera
