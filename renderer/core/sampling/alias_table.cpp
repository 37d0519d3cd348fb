#include "sampling/alias_table.h"

#include <cmath>

namespace tessera {

AliasTable::AliasTable(const std::vector<float> &weights) {
  const size_t n = weights.size();
  if (n == 0) return;
  // Negative, NaN or infinite weights count as zero: one bad light must not disable the rest.
  auto usable = [](float w) { return std::isfinite(w) && w > 0 ? w : 0.0f; };
  double total = 0;
  for (float w : weights) total += usable(w);
  bins_.resize(n);
  // A table of all-zero weights samples uniformly rather than dividing by zero.
  std::vector<double> scaled(n);
  for (size_t i = 0; i < n; ++i) {
    double p = total > 0 ? usable(weights[i]) / total : 1.0 / double(n);
    bins_[i].pmf = float(p);
    scaled[i] = p * double(n);
  }
  std::vector<uint32_t> small, large;
  for (size_t i = 0; i < n; ++i) (scaled[i] < 1.0 ? small : large).push_back(uint32_t(i));
  while (!small.empty() && !large.empty()) {
    uint32_t s = small.back(), l = large.back();
    small.pop_back();
    large.pop_back();
    bins_[s].q = float(scaled[s]);
    bins_[s].alias = l;
    scaled[l] = (scaled[l] + scaled[s]) - 1.0;
    (scaled[l] < 1.0 ? small : large).push_back(l);
  }
  for (uint32_t i : large) bins_[i].q = 1, bins_[i].alias = i;
  for (uint32_t i : small) bins_[i].q = 1, bins_[i].alias = i;  // round-off leftovers
}

}  // namespace tessera
