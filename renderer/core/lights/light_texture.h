// The image of a textured light (UsdLux `inputs:texture:file`, read and converted into
// the rendering space by the delegate): RGB texels with bilinear lookups, and for a
// DomeLight the 2-D piecewise-constant distribution that importance-samples it.
// Built once when the delegate hands the image over (`_core.Light.texture`) and never
// changed after, so every light and thread that reads it shares one copy.
#pragma once

#include <cstdint>
#include <vector>

#include "math/vec.h"

namespace tessera {

// A piecewise-constant density over [0,1)^2 in n_v rows of n_u cells: a row is chosen from
// the marginal distribution of the rows' sums, then a cell within it from the row's own
// (conditional) distribution; each by binary search of its CDF, O(log n) per sample.
class Distribution2D {
 public:
  Distribution2D() = default;
  // `func` holds n_v rows of n_u non-negative values.
  Distribution2D(const std::vector<float> &func, int n_u, int n_v);
  bool empty() const { return n_u_ == 0; }
  // A point of [0,1)^2 for u in [0,1)^2 (u.x picks the cell in the row, u.y the row),
  // with its density (with respect to area in [0,1)^2).
  Vec2 sample(Vec2 u, float *pdf) const;
  float pdf(Vec2 p) const;
  // The grid and its CDFs, which lights/latlong.h's templates (over a math policy, for
  // one point and for the path stream's lanes) search.
  int n_u() const { return n_u_; }
  int n_v() const { return n_v_; }
  const float *marginal_cdf() const { return marginal_cdf_.data(); }
  const float *conditional_cdf() const { return conditional_cdf_.data(); }

 private:
  int n_u_ = 0, n_v_ = 0;
  std::vector<float> marginal_cdf_;     // n_v + 1
  std::vector<float> conditional_cdf_;  // n_v rows of n_u + 1
};

class LightTexture {
 public:
  // The sampling distribution's largest grid; larger maps are sampled by cells of
  // several texels (each its texels' mean), uniformly within a cell.
  static constexpr int kMaxDistributionWidth = 1024, kMaxDistributionHeight = 512;

  // `rgb`: height rows of width RGB texels, the first row the image's top.
  LightTexture(const float *rgb, int width, int height);

  int width() const { return width_; }
  int height() const { return height_; }
  const std::vector<float> &texels() const { return texels_; }

  // Bilinear lookup at image coordinates (s, t) in [0,1]^2, s to the right and t down
  // from the top-left corner, texel (i, j) centred at ((i + 0.5) / width, (j + 0.5) / height).
  // `wrap_s` repeats s (a lat-long map's longitude), otherwise edges clamp. A dome's
  // lookups take lights/latlong.h's latlong_lookup, its form over a math policy.
  Vec3 lookup(float s, float t, bool wrap_s) const;

  // The mean texel, each weighted by the solid angle it covers as a lat-long map (for
  // a dome's power) and unweighted (a rect's).
  Vec3 mean_latlong() const { return mean_latlong_; }
  Vec3 mean_area() const { return mean_area_; }

  // The lat-long importance-sampling distribution over (s, t): luminance x sin(theta)
  // per texel, the luminance the largest among the texels whose bilinear footprint
  // reaches into the texel, so the density is positive wherever the radiance is; on a
  // grid of at most kMaxDistributionWidth x kMaxDistributionHeight cells.
  const Distribution2D &latlong_distribution() const { return distribution_; }

 private:
  Vec3 texel(int i, int j) const {
    const float *p = &texels_[3 * (size_t(j) * size_t(width_) + size_t(i))];
    return Vec3(p[0], p[1], p[2]);
  }
  int width_ = 0, height_ = 0;
  std::vector<float> texels_;
  Vec3 mean_latlong_{0}, mean_area_{0};
  Distribution2D distribution_;
};

// A DomeLight's lat-long parameterisation (direction <-> (s, t)) and the templated
// lookups and searches are in lights/latlong.h.

}  // namespace tessera
