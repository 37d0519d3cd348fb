// A block of pixels rendered as a stream of paths: kLanes paths advance one vertex at a
// time together, their rays traced as one Embree packet, and a lane whose path ends takes
// the block's next (pixel, sample) at once, so the lanes stay full. Each path is a
// function of its (pixel, sample) alone and a pixel's samples are summed in sample order,
// so the pixels are bit-identical to trace_path()'s, whatever the block.
#pragma once

#include <cstdint>

#include "camera/camera.h"
#include "film/film.h"
#include "geometry/scene.h"
#include "integrator/path_tracer.h"
#include "sampling/pixel_filter.h"

namespace tessera {

struct PixelBlock {
  int x0, y0, x1, y1;  // half-open
  int width() const { return x1 - x0; }
};

// Called once per pixel of the block, in row-major order, with its samples summed.
class PixelSink {
 public:
  virtual ~PixelSink() = default;
  virtual void pixel(int x, int y, const PixelAccumulator &acc) = 0;
};

// Whether some vertices of `scene` would be computed across the lanes: it has no volume
// and a lane material (plain Lambert, not emissive). Without, every vertex takes the
// scalar code one lane at a time and the stream gains nothing: on the VDB cloud of
// bench/volume_cloud.py it was within 2% of one path at a time (best of 20 renders each).
bool stream_has_lane_work(const Scene &scene);

// Returns the number of samples dropped for being NaN or infinite.
uint64_t render_block_stream(const Scene &scene, const CameraModel &camera, const PixelFilter &filter,
                             const IntegratorSettings &settings, int samples, float frame, uint32_t seed,
                             PixelBlock block, PixelSink &sink);

}  // namespace tessera
