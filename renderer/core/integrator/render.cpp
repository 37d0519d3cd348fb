#include "integrator/render.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <mutex>

#include "film/film.h"
#include "integrator/path_stream.h"
#include "integrator/path_tracer.h"
#include "sampling/pixel_filter.h"
#include "sampling/sobol.h"

namespace tessera {

namespace {
constexpr int kTileSize = 16;

// Writes each finished pixel's AOVs into the result.
class FilmSink : public PixelSink {
 public:
  FilmSink(RenderResult &result, const std::vector<AovInfo> &aovs, Window window)
      : result_(result), aovs_(aovs), window_(window) {}
  void pixel(int px, int py, const PixelAccumulator &acc) override {
    const size_t i = size_t(py - window_.y0) * result_.width + size_t(px - window_.x0);
    for (const AovInfo &a : aovs_) acc.resolve(a.aov, &result_.aovs[a.name][i * a.channels]);
  }

 private:
  RenderResult &result_;
  const std::vector<AovInfo> &aovs_;
  const Window window_;
};

// One path at a time (trace_path); returns the samples dropped for being NaN or infinite.
uint64_t render_block_paths(const Scene &scene, const CameraModel &camera, const PixelFilter &filter,
                            const IntegratorSettings &integ, const RenderSettings &settings, PixelBlock block,
                            PixelSink &sink) {
  uint64_t nans = 0;
  for (int py = block.y0; py < block.y1; ++py) {
    for (int px = block.x0; px < block.x1; ++px) {
      PixelAccumulator acc;
      DimensionSeeds seeds(Sampler::pixel_seed(uint32_t(px), uint32_t(py), settings.frame, settings.seed));
      // A pixel's camera rays are nearly parallel: Embree traces them a packet at a time.
      for (int s0 = 0; s0 < settings.samples; s0 += Scene::kPacketSize) {
        const int count = std::min(Scene::kPacketSize, settings.samples - s0);
        Ray rays[Scene::kPacketSize];
        Hit hits[Scene::kPacketSize];
        for (int i = 0; i < count; ++i)
          rays[i] = generate_camera_ray(camera, filter, Sampler(seeds, uint32_t(s0 + i)), px, py);
        scene.intersect_packet(rays, count, true, hits);
        for (int i = 0; i < count; ++i) {
          const Sampler sampler(seeds, uint32_t(s0 + i));
          PathSample ps = trace_path(scene, camera, rays[i], sampler, integ, &hits[i]);
          if (!is_finite(ps.L)) {
            ++nans;
            acc.add_invalid();
            continue;
          }
          acc.add(ps);
        }
      }
      sink.pixel(px, py, acc);
    }
  }
  return nans;
}
}  // namespace

RenderResult render(const Scene &scene, const RenderSettings &settings, Window window,
                    const std::vector<std::string> &aov_names, const ProgressFn &progress) {
  if (settings.width <= 0 || settings.height <= 0) throw std::invalid_argument("resolution must be positive");
  if (window.x0 < 0 || window.y0 < 0 || window.x1 > settings.width || window.y1 > settings.height ||
      window.width() <= 0 || window.height() <= 0)
    throw std::invalid_argument("window must be a non-empty rectangle inside the image");
  if (settings.samples <= 0) throw std::invalid_argument("samples must be positive");

  std::vector<AovInfo> aovs;
  for (const std::string &n : aov_names) aovs.push_back(find_aov(n));

  const auto start = std::chrono::steady_clock::now();
  const PixelFilter filter(settings.filter, settings.filter_width);
  const CameraModel camera(scene.camera(), settings.width, settings.height);
  IntegratorSettings integ;
  integ.max_depth = std::max(0, settings.max_depth);
  integ.roulette_depth = std::max(1, settings.roulette_depth);
  integ.clamp_indirect = std::max(0.0f, settings.clamp_indirect);
  integ.surface_aovs = false;
  for (const AovInfo &a : aovs) integ.surface_aovs |= is_first_hit_aov(a.aov);

  RenderResult result;
  result.width = window.width();
  result.height = window.height();
  const size_t pixel_count = size_t(result.width) * size_t(result.height);
  for (const AovInfo &a : aovs) {
    result.aovs[a.name].assign(pixel_count * a.channels, 0.0f);
    result.channels[a.name] = a.channels;
  }

  // By default the stream runs where its lanes are wide and it has vertices to compute
  // across them; the pixels are the same either way.
  const bool use_stream =
      settings.path_stream < 0 ? kWideLanes && stream_has_lane_work(scene) : settings.path_stream > 0;
  const int tiles_x = (result.width + kTileSize - 1) / kTileSize;
  const int tiles_y = (result.height + kTileSize - 1) / kTileSize;
  std::atomic<uint64_t> done_pixels{0}, nan_count{0};
  std::atomic<bool> cancelled{false};
  std::mutex progress_mutex;
  auto last_report = std::chrono::steady_clock::now();

  auto render_tile = [&](int tile) {
    if (cancelled.load(std::memory_order_relaxed)) return;
    const int tx = tile % tiles_x, ty = tile / tiles_x;
    const int px0 = window.x0 + tx * kTileSize, py0 = window.y0 + ty * kTileSize;
    const int px1 = std::min(px0 + kTileSize, window.x1), py1 = std::min(py0 + kTileSize, window.y1);
    FilmSink sink(result, aovs, window);
    const PixelBlock block{px0, py0, px1, py1};
    const uint64_t local_nans =
        use_stream ? render_block_stream(scene, camera, filter, integ, settings.samples, settings.frame, settings.seed,
                                         block, sink)
                   : render_block_paths(scene, camera, filter, integ, settings, block, sink);
    nan_count += local_nans;
    const uint64_t done = done_pixels += uint64_t(px1 - px0) * uint64_t(py1 - py0);
    if (progress) {
      std::unique_lock<std::mutex> lock(progress_mutex, std::try_to_lock);
      auto now = std::chrono::steady_clock::now();
      if (lock.owns_lock() && now - last_report > std::chrono::milliseconds(100)) {
        last_report = now;
        if (!progress(done, pixel_count)) cancelled = true;
      }
    }
  };

  auto run = [&] {
    // One tile per task (simple_partitioner): tiles differ in cost, so threads take them
    // one at a time and the frame's last tiles spread over the threads.
    tbb::parallel_for(tbb::blocked_range<int>(0, tiles_x * tiles_y, 1),
                      [&](const tbb::blocked_range<int> &r) {
                        for (int t = r.begin(); t != r.end(); ++t) render_tile(t);
                      },
                      tbb::simple_partitioner());
  };
  if (settings.threads > 0) {
    tbb::task_arena arena(settings.threads);
    arena.execute(run);
  } else {
    run();
  }
  if (cancelled) throw Cancelled();
  if (progress && !progress(pixel_count, pixel_count)) throw Cancelled();

  result.nan_count = nan_count;
  result.samples = uint64_t(pixel_count) * uint64_t(settings.samples);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace tessera
