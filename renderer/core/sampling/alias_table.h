// Walker/Vose alias table: O(1) sampling of a discrete distribution.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "math/math_policy.h"

namespace tessera {

class AliasTable {
 public:
  AliasTable() = default;
  explicit AliasTable(const std::vector<float> &weights);

  bool empty() const { return bins_.empty(); }
  size_t size() const { return bins_.size(); }
  float pmf(uint32_t i) const { return bins_[i].pmf; }
  // pmf(i) on the lanes of `active`.
  template <class M>
  typename M::F pmf(typename M::UInt i, typename M::Mask active) const {
    return M::gather(&bins_.data()->pmf, typename M::Int(i) * 3, active);
  }

  // Returns the index for `u` in [0,1), with its probability (pmf(index)) and `u`
  // remapped to [0,1) within the part of [0,1) that chose the index: uniform and
  // independent of the choice, so it can be reused (for a light sample's first
  // coordinate, say) instead of drawing another dimension.
  uint32_t sample(float u, float *pmf_out, float *u_rest) const {
    return sample<ScalarMath>(u, true, pmf_out, u_rest);
  }
  // The same over a math policy (math/math_policy.h): the path stream samples its lanes'
  // lights with it, reading the bins of the lanes in `active`.
  template <class M>
  typename M::UInt sample(typename M::F u, typename M::Mask active, typename M::F *pmf_out,
                          typename M::F *u_rest) const;

 private:
  struct Bin {
    float q = 0;    // probability of keeping this bin
    float pmf = 0;  // normalised weight of this index
    uint32_t alias = 0;
  };
  std::vector<Bin> bins_;
};

template <class M>
typename M::UInt AliasTable::sample(typename M::F u, typename M::Mask active, typename M::F *pmf_out,
                                    typename M::F *u_rest) const {
  using F = typename M::F;
  using Int = typename M::Int;
  using UInt = typename M::UInt;
  const uint32_t n = uint32_t(bins_.size());
  const F scaled = u * float(n);
  UInt index = UInt(M::truncate(scaled));
  index = M::select(index < n - 1, index, UInt{} + (n - 1));
  const F frac = scaled - M::to_float(Int(index));
  // The bins as an array of 4-byte words, which the lanes gather from.
  static_assert(sizeof(Bin) == 12 && offsetof(Bin, q) == 0 && offsetof(Bin, pmf) == 4 && offsetof(Bin, alias) == 8);
  const float *words = &bins_.data()->q;
  const Int word = Int(index) * 3;
  const F q = M::gather(words, word, active);
  const UInt alias = UInt(M::gather(reinterpret_cast<const int32_t *>(words), word + 2, active));
  const auto keep = frac < q;
  const UInt chosen = M::select(keep, index, alias);
  const F rest = M::select(keep, frac / q, (frac - q) / (1.0f - q));
  *pmf_out = M::gather(words, Int(chosen) * 3 + 1, active);
  // Rounding may land on 1 exactly; the largest float below 1 keeps the range half-open.
  *u_rest = M::min(M::max(rest, F{}), F{} + 0x1.fffffep-1f);
  return chosen;
}

}  // namespace tessera
