// Importance-sampled, separable pixel filters (no splatting). A sample's offset from the
// pixel centre is drawn proportionally to the filter, so every sample carries the same
// weight and a pixel's value never depends on its neighbours' samples.
#pragma once

#include <string>
#include <vector>

#include "math/vec.h"

namespace tessera {

class PixelFilter {
 public:
  // kind: "gaussian" | "blackman-harris" | "box"; width: full support in pixels.
  PixelFilter(const std::string &kind, float width);
  // Offset from the pixel centre, in pixels.
  Vec2 sample(Vec2 u) const { return {sample_1d(u.x), sample_1d(u.y)}; }
  float radius() const { return radius_; }
  // The normalised 1D profile actually sampled (piecewise-constant over its table).
  float pdf_1d(float x) const;

 private:
  float sample_1d(float u) const;
  float search_inverse(float u) const;  // exact inverse of the tabulated CDF
  float radius_;
  std::vector<float> cdf_;  // size bins+1, cdf_[0] = 0, cdf_[bins] = 1
  std::vector<float> pdf_;  // per bin, normalised over [-radius, radius]
  std::vector<float> inverse_cdf_;  // offsets at uniformly spaced u, for O(1) sampling
};

}  // namespace tessera
