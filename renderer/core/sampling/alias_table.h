// Walker/Vose alias table: O(1) sampling of a discrete distribution.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace tessera {

class AliasTable {
 public:
  AliasTable() = default;
  explicit AliasTable(const std::vector<float> &weights);

  bool empty() const { return bins_.empty(); }
  size_t size() const { return bins_.size(); }
  // Returns the index; `u` in [0,1). pmf(index) is the normalised weight.
  uint32_t sample(float u, float *pmf_out) const;
  // The same choice, plus `u` remapped to [0,1) within the part of [0,1) that chose the
  // index: uniform and independent of the choice, so it can be reused (for a light
  // sample's first coordinate, say) instead of drawing another dimension.
  uint32_t sample(float u, float *pmf_out, float *u_rest) const;
  float pmf(uint32_t i) const { return bins_[i].pmf; }

  struct Bin {
    float q = 0;    // probability of keeping this bin
    float pmf = 0;  // normalised weight of this index
    uint32_t alias = 0;
  };
  // For code that samples many values at once with sample()'s operations
  // (integrator/path_stream.cpp's lanes).
  const Bin &bin(uint32_t i) const { return bins_[i]; }

 private:
  std::vector<Bin> bins_;
};

}  // namespace tessera
