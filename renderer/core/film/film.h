// AOVs and how one pixel's samples become its values. Colour-like AOVs are averages of
// importance-filtered samples; depth, normal, position and ids come from the pixel's
// closest sample (a "closest" filter, as compositors expect for data channels).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "math/vec.h"

namespace tessera {

enum class Aov : uint8_t {
  color,         // RGBA: beauty with coverage alpha
  alpha,
  depth,         // camera-space distance along the view axis; +inf where nothing was hit
  normal,        // world-space shading normal (front side)
  position,      // world-space position
  albedo,        // directional albedo of the first surface
  prim_id,
  instance_id,
  sample_count,
  emission,      // emitters seen directly
  direct,        // light that arrives after one scattering event
  indirect,      // everything after more than one
  volume,        // paths whose first event was in a volume (emission or scattering)
};

struct AovInfo {
  Aov aov;
  const char *name;
  int channels;
};

// Whether `aov` is one of the first surface's data (what record_first_hit fills in).
inline bool is_first_hit_aov(Aov aov) {
  return aov == Aov::depth || aov == Aov::normal || aov == Aov::position || aov == Aov::albedo ||
         aov == Aov::prim_id || aov == Aov::instance_id;
}

// The list the bindings and docs/aovs.md are written from.
const std::vector<AovInfo> &aov_table();
// Throws std::invalid_argument naming the valid AOVs.
AovInfo find_aov(const std::string &name);

// What one camera sample produced.
struct PathSample {
  Vec3 L{0};
  Vec3 emission{0}, direct{0}, indirect{0}, volume{0};
  float alpha = 0;
  bool hit = false;
  float depth = kInf;
  Vec3 normal{0}, position{0}, albedo{0};
  float prim_id = -1, instance_id = -1;
};

class PixelAccumulator {
 public:
  void add(const PathSample &s);
  void add_invalid() { ++count_; }  // a sample dropped for being NaN/Inf still counts
  // Writes `aov`'s channels for this pixel into out.
  void resolve(Aov aov, float *out) const;

 private:
  Vec3 L_{0}, emission_{0}, direct_{0}, indirect_{0}, volume_{0}, albedo_{0};
  float alpha_ = 0;
  uint32_t count_ = 0;
  PathSample closest_;
};

}  // namespace tessera
