// Owen-scrambled, padded 2D Sobol sampler (Burley 2020, "Practical Hash-based Owen
// Scrambling", JCGT 9(4)). Each pixel dimension pair draws from the first two Sobol
// dimensions, scrambled with its own seed, with the sample index shuffled by a nested
// uniform scramble so that dimension pairs stay decorrelated. Every value depends only on
// (pixel, sample index, frame, seed): the property that makes tiles bit-identical.
#pragma once

#include <cstdint>

#include "math/bits.h"
#include "math/math_policy.h"
#include "math/vec.h"
#include "sampling/hash.h"

namespace tessera {

// Laine-Karras style permutation: each output bit depends only on the input bits below it.
// U is uint32_t or a vector of them (math/lanes.h).
template <class U>
inline U laine_karras_permutation(U x, U seed) {
  x ^= x * 0x3d20adeaU;
  x += seed;
  x *= (seed >> 16) | 1U;
  x ^= x * 0x05526c56U;
  x ^= x * 0x53a22864U;
  return x;
}

// Owen scrambling of a 32-bit fixed-point value in [0,1): bit k depends on bits above k.
inline uint32_t nested_uniform_scramble(uint32_t x, uint32_t seed) {
  return reverse_bits(laine_karras_permutation(reverse_bits(x), seed));
}

// Sobol dimension 0 is the van der Corput sequence; dimension 1 uses the generator matrix
// of the primitive polynomial x + 1 (direction numbers v_k = v_{k-1} ^ (v_{k-1} >> 1)).
inline uint32_t sobol_dimension0(uint32_t index) { return reverse_bits(index); }

// reverse_bits(sobol_dimension1(i)), the form Owen scrambling works on. Dimension 1's
// generator matrix is Pascal's triangle mod 2, so by Lucas's theorem bit m of the
// reversed value is the XOR of the index bits k whose positions (as 5-bit numbers) hold
// every bit of m: a superset-sum transform, five shift-mask-XOR steps. U is uint32_t or a
// vector of them (math/lanes.h); no table lookups, so the lanes need no gathers.
template <class U>
inline U sobol_dimension1_reversed(U index) {
  index ^= (index >> 1) & 0x55555555U;
  index ^= (index >> 2) & 0x33333333U;
  index ^= (index >> 4) & 0x0F0F0F0FU;
  index ^= (index >> 8) & 0x00FF00FFU;
  index ^= (index >> 16) & 0x0000FFFFU;
  return index;
}

inline uint32_t sobol_dimension1(uint32_t index) { return reverse_bits(sobol_dimension1_reversed(index)); }

// One dimension's scramble seeds: the 1D value's, the sample index's shuffle and a 2D
// draw's two coordinates'. Over a math policy (math/math_policy.h): the path stream hashes
// and draws its lanes' samples, each of its own pixel and dimension, with the same code.
template <class M>
struct DrawSeeds {
  typename M::UInt value, shuffle, x, y;
};

template <class M>
inline DrawSeeds<M> hash_draw_seeds(typename M::UInt pixel_seed, typename M::UInt dim) {
  DrawSeeds<M> s;
  s.value = hash_combine(pixel_seed, dim);
  s.shuffle = hash_u32(s.value ^ 0xa511e9b3U);
  // The two coordinates' scramble seeds: one hash, and an odd-multiplier bijection of it.
  s.x = hash_u32(s.value ^ 0x63d83595U);
  s.y = (s.x ^ 0x3d2b9f21U) * 0x2c1b3c6dU;
  return s;
}

// The sample index shuffled per dimension: nested_uniform_scramble(index, ...), from the
// index's bit reversal, which a sample computes once rather than once per dimension.
template <class M>
inline typename M::UInt shuffled_index(typename M::UInt reversed_index, const DrawSeeds<M> &s) {
  return M::reverse_bits(laine_karras_permutation(reversed_index, s.shuffle));
}

// A 1D value: nested_uniform_scramble(sobol_dimension0(i)) = reverse(LK(i)), two bit
// reversals saved.
template <class M>
inline typename M::F draw_1d(typename M::UInt reversed_index, const DrawSeeds<M> &s) {
  return M::to_unit_float_reversed(laine_karras_permutation(shuffled_index<M>(reversed_index, s), s.value));
}

// A 2D draw: nested_uniform_scramble(sobol_dimension0/1(shuffled), seed), whose final
// reversals happen inside to_unit_float_reversed.
template <class M>
inline void draw_2d(typename M::UInt reversed_index, const DrawSeeds<M> &s, typename M::F *x, typename M::F *y) {
  const typename M::UInt shuffled = shuffled_index<M>(reversed_index, s);
  *x = M::to_unit_float_reversed(laine_karras_permutation(shuffled, s.x));
  *y = M::to_unit_float_reversed(laine_karras_permutation(sobol_dimension1_reversed(shuffled), s.y));
}

// The scramble seeds of one pixel's dimensions. Every sample of a pixel uses the same
// ones, so they are hashed on a dimension's first use in the pixel rather than at every
// sample (four hashes per 2D draw). Dimensions past kCached are hashed every time.
class DimensionSeeds {
 public:
  using Seeds = DrawSeeds<ScalarMath>;
  static constexpr uint32_t kCached = 64;

  explicit DimensionSeeds(uint32_t pixel_seed) : pixel_seed_(pixel_seed) {}
  uint32_t pixel_seed() const { return pixel_seed_; }

  static Seeds hash(uint32_t pixel_seed, uint32_t dim) { return hash_draw_seeds<ScalarMath>(pixel_seed, dim); }

  Seeds get(uint32_t dim) {
    if (dim >= kCached) return hash(pixel_seed_, dim);
    if (!(known_ >> dim & 1)) {
      seeds_[dim] = hash(pixel_seed_, dim);
      known_ |= uint64_t(1) << dim;
    }
    return seeds_[dim];
  }

 private:
  uint32_t pixel_seed_;
  uint64_t known_ = 0;
  Seeds seeds_[kCached];
};

class Sampler {
 public:
  // The per-pixel part of the seed: hashed once per pixel, shared by its samples.
  static uint32_t pixel_seed(uint32_t pixel_x, uint32_t pixel_y, float frame, uint32_t seed) {
    uint32_t h = hash_combine(hash_u32(seed), pixel_x);
    h = hash_combine(h, pixel_y);
    return hash_combine(h, float_bits(frame));
  }

  // `seeds` is the pixel's cache, shared by its samples (not by threads); without one, the
  // sampler hashes each dimension's seeds itself. Values are the same either way.
  Sampler(uint32_t pixel_seed, uint32_t sample_index)
      : index_(sample_index), reversed_index_(reverse_bits(sample_index)), pixel_seed_(pixel_seed),
        seeds_(nullptr) {}
  Sampler(DimensionSeeds &seeds, uint32_t sample_index)
      : index_(sample_index), reversed_index_(reverse_bits(sample_index)), pixel_seed_(seeds.pixel_seed()),
        seeds_(&seeds) {}

  // Dimension `dim` (or pair `dim`): a value depends only on its dimension, so a caller
  // leaves out the dimensions it does not need without shifting the ones it does.
  float sample_1d(uint32_t dim) const { return draw_1d<ScalarMath>(reversed_index_, seeds(dim)); }
  Vec2 sample_2d(uint32_t dim) const {
    Vec2 u;
    draw_2d<ScalarMath>(reversed_index_, seeds(dim), &u.x, &u.y);
    return u;
  }

  // A seed unique to this (pixel, sample) and `tag`, for streams of variable length.
  uint64_t stream_seed(uint32_t tag) const {
    uint32_t a = hash_combine(pixel_seed_, index_);
    return (uint64_t(hash_combine(a, tag)) << 32) | hash_combine(a ^ 0x68e31da4U, tag);
  }

 private:
  DimensionSeeds::Seeds seeds(uint32_t dim) const {
    return seeds_ ? seeds_->get(dim) : DimensionSeeds::hash(pixel_seed_, dim);
  }

  uint32_t index_;
  uint32_t reversed_index_;
  uint32_t pixel_seed_;
  DimensionSeeds *seeds_;
};

}  // namespace tessera
