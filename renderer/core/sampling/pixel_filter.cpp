#include "sampling/pixel_filter.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace tessera {

namespace {
constexpr int kBins = 512;
constexpr int kInverseEntries = 4096;

float filter_profile(const std::string &kind, float x, float radius) {
  if (kind == "box") return 1;
  if (kind == "gaussian") {
    // sigma = radius/3 puts the truncation at 3 sigma; subtracting the edge value makes
    // the profile reach zero at the support boundary (as pbrt does).
    float sigma = radius / 3;
    auto g = [&](float v) { return std::exp(-v * v / (2 * sigma * sigma)); };
    return std::max(0.0f, g(x) - g(radius));
  }
  if (kind == "blackman-harris") {
    float t = (x + radius) / (2 * radius);  // 0..1 across the support
    return 0.35875f - 0.48829f * std::cos(2 * kPi * t) + 0.14128f * std::cos(4 * kPi * t) -
           0.01168f * std::cos(6 * kPi * t);
  }
  throw std::invalid_argument("unknown pixel filter '" + kind +
                              "' (expected gaussian, blackman-harris or box)");
}
}  // namespace

PixelFilter::PixelFilter(const std::string &kind, float width) : radius_(std::max(width, 1e-3f) / 2) {
  pdf_.resize(kBins);
  cdf_.resize(kBins + 1);
  double total = 0;
  for (int i = 0; i < kBins; ++i) {
    float x = -radius_ + (i + 0.5f) * (2 * radius_ / kBins);
    pdf_[i] = filter_profile(kind, x, radius_);
    total += pdf_[i];
  }
  double acc = 0;
  cdf_[0] = 0;
  float bin_width = 2 * radius_ / kBins;
  for (int i = 0; i < kBins; ++i) {
    acc += pdf_[i];
    cdf_[i + 1] = float(acc / total);
    pdf_[i] = float(pdf_[i] / (total * bin_width));
  }
  cdf_[kBins] = 1;
  // Tabulate the inverse CDF finely; sampling interpolates it instead of searching.
  inverse_cdf_.resize(kInverseEntries + 1);
  for (int i = 0; i <= kInverseEntries; ++i) inverse_cdf_[i] = search_inverse(float(i) / kInverseEntries);
}

float PixelFilter::sample_1d(float u) const {
  float f = u * kInverseEntries;
  int i = std::min(int(f), kInverseEntries - 1);
  float t = f - float(i);
  return inverse_cdf_[i] * (1 - t) + inverse_cdf_[i + 1] * t;
}

float PixelFilter::search_inverse(float u) const {
  int bin = int(std::upper_bound(cdf_.begin(), cdf_.end(), u) - cdf_.begin()) - 1;
  bin = std::clamp(bin, 0, kBins - 1);
  float span = cdf_[bin + 1] - cdf_[bin];
  float t = span > 0 ? (u - cdf_[bin]) / span : 0.5f;
  return -radius_ + (bin + t) * (2 * radius_ / kBins);
}

float PixelFilter::pdf_1d(float x) const {
  if (x < -radius_ || x >= radius_) return 0;
  int bin = std::clamp(int((x + radius_) / (2 * radius_) * kBins), 0, kBins - 1);
  return pdf_[bin];
}

}  // namespace tessera
