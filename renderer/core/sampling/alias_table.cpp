#include "sampling/alias_table.h"

#include <algorithm>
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

uint32_t AliasTable::sample(float u, float *pmf_out, float *u_rest) const {
  const size_t n = bins_.size();
  float scaled = u * float(n);
  uint32_t i = std::min(uint32_t(scaled), uint32_t(n - 1));
  float frac = scaled - float(i);
  const Bin &b = bins_[i];
  uint32_t chosen;
  float rest;
  if (frac < b.q) {
    chosen = i;
    rest = frac / b.q;
  } else {
    chosen = b.alias;
    rest = (frac - b.q) / (1 - b.q);
  }
  if (pmf_out) *pmf_out = bins_[chosen].pmf;
  // Rounding may land on 1 exactly; the largest float below 1 keeps the range half-open.
  *u_rest = std::min(std::max(rest, 0.0f), 0x1.fffffep-1f);
  return chosen;
}

uint32_t AliasTable::sample(float u, float *pmf_out) const {
  const size_t n = bins_.size();
  float scaled = u * float(n);
  uint32_t i = std::min(uint32_t(scaled), uint32_t(n - 1));
  float frac = scaled - float(i);
  uint32_t chosen = frac < bins_[i].q ? i : bins_[i].alias;
  if (pmf_out) *pmf_out = bins_[chosen].pmf;
  return chosen;
}

}  // namespace tessera
