// Owen-scrambled, padded 2D Sobol sampler (Burley 2020, "Practical Hash-based Owen
// Scrambling", JCGT 9(4)). Each pixel dimension pair draws from the first two Sobol
// dimensions, scrambled with its own seed, with the sample index shuffled by a nested
// uniform scramble so that dimension pairs stay decorrelated. Every value depends only on
// (pixel, sample index, frame, seed): the property that makes tiles bit-identical.
#pragma once

#include <cstdint>

#include "math/vec.h"
#include "sampling/hash.h"

namespace tessera {

// Bit reversal one byte at a time: four table lookups instead of five mask-and-shift
// rounds (it sits on the hottest path, several times per sample dimension).
struct ByteReversalTable {
  uint8_t byte[256];
  constexpr ByteReversalTable() : byte{} {
    for (int i = 0; i < 256; ++i) {
      int r = 0;
      for (int b = 0; b < 8; ++b)
        if (i & (1 << b)) r |= 1 << (7 - b);
      byte[i] = uint8_t(r);
    }
  }
};
inline constexpr ByteReversalTable kByteReversal{};

inline uint32_t reverse_bits(uint32_t x) {
  return (uint32_t(kByteReversal.byte[x & 0xFF]) << 24) | (uint32_t(kByteReversal.byte[(x >> 8) & 0xFF]) << 16) |
         (uint32_t(kByteReversal.byte[(x >> 16) & 0xFF]) << 8) | uint32_t(kByteReversal.byte[x >> 24]);
}

// Laine-Karras style permutation: each output bit depends only on the input bits below it.
inline uint32_t laine_karras_permutation(uint32_t x, uint32_t seed) {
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

// The generator matrix applied one byte of the index at a time: the shuffled indices
// below use all 32 bits, so a bit-by-bit loop would run 32 times per sample.
struct SobolDimension1Table {
  uint32_t byte[4][256];
  constexpr SobolDimension1Table() : byte{} {
    uint32_t v[32] = {};
    v[0] = 0x80000000U;
    for (int k = 1; k < 32; ++k) v[k] = v[k - 1] ^ (v[k - 1] >> 1);
    for (int b = 0; b < 4; ++b)
      for (int i = 0; i < 256; ++i) {
        uint32_t r = 0;
        for (int bit = 0; bit < 8; ++bit)
          if (i & (1 << bit)) r ^= v[8 * b + bit];
        byte[b][i] = r;
      }
  }
};
inline constexpr SobolDimension1Table kSobolDimension1{};

inline uint32_t sobol_dimension1(uint32_t index) {
  return kSobolDimension1.byte[0][index & 0xFF] ^ kSobolDimension1.byte[1][(index >> 8) & 0xFF] ^
         kSobolDimension1.byte[2][(index >> 16) & 0xFF] ^ kSobolDimension1.byte[3][index >> 24];
}

inline float to_unit_float(uint32_t x) {
  // 24 significant bits: the result is always < 1.
  return float(x >> 8) * 0x1p-24f;
}

class Sampler {
 public:
  Sampler(uint32_t pixel_x, uint32_t pixel_y, uint32_t sample_index, float frame, uint32_t seed)
      : index_(sample_index) {
    uint32_t h = hash_combine(hash_u32(seed), pixel_x);
    h = hash_combine(h, pixel_y);
    pixel_seed_ = hash_combine(h, float_bits(frame));
  }

  // nested_uniform_scramble(sobol_dimension0(i)) = reverse(LK(i)): two bit reversals saved.
  float get_1d() {
    uint32_t dim_seed = hash_combine(pixel_seed_, dimension_++);
    uint32_t shuffled = nested_uniform_scramble(index_, hash_u32(dim_seed ^ 0xa511e9b3U));
    return to_unit_float(reverse_bits(laine_karras_permutation(shuffled, dim_seed)));
  }

  Vec2 get_2d() {
    uint32_t dim_seed = hash_combine(pixel_seed_, dimension_++);
    uint32_t shuffled = nested_uniform_scramble(index_, hash_u32(dim_seed ^ 0xa511e9b3U));
    // The two coordinates' scramble seeds: one hash, and an odd-multiplier bijection of it.
    uint32_t seed_x = hash_u32(dim_seed ^ 0x63d83595U);
    uint32_t seed_y = (seed_x ^ 0x3d2b9f21U) * 0x2c1b3c6dU;
    uint32_t x = reverse_bits(laine_karras_permutation(shuffled, seed_x));
    uint32_t y = nested_uniform_scramble(sobol_dimension1(shuffled), seed_y);
    return {to_unit_float(x), to_unit_float(y)};
  }

  // Jump to a fixed dimension so that the camera's dimensions never shift when a path
  // consumes a variable number of samples.
  void start_dimension(uint32_t d) { dimension_ = d; }

  // A seed unique to this (pixel, sample) and `tag`, for streams of variable length.
  uint64_t stream_seed(uint32_t tag) const {
    uint32_t a = hash_combine(pixel_seed_, index_);
    return (uint64_t(hash_combine(a, tag)) << 32) | hash_combine(a ^ 0x68e31da4U, tag);
  }

 private:
  uint32_t index_;
  uint32_t pixel_seed_;
  uint32_t dimension_ = 0;
};

}  // namespace tessera
