// Bit operations the samplers build on: bit reversal and 24-bit fixed point to [0,1).
#pragma once

#include <cstdint>

namespace tessera {

// Bit reversal: a byte swap, then nibbles, pairs and bits swapped in place. Fifteen
// register operations that inline everywhere (it runs several times per dimension).
constexpr uint32_t reverse_bits(uint32_t x) {
  x = __builtin_bswap32(x);
  x = ((x >> 4) & 0x0F0F0F0FU) | ((x & 0x0F0F0F0FU) << 4);
  x = ((x >> 2) & 0x33333333U) | ((x & 0x33333333U) << 2);
  return ((x >> 1) & 0x55555555U) | ((x & 0x55555555U) << 1);
}

inline float to_unit_float(uint32_t x) {
  // 24 significant bits: the result is always < 1.
  return float(x >> 8) * 0x1p-24f;
}

// Bytes with their bits reversed.
struct ByteReversalTable {
  uint8_t byte[256];
  constexpr ByteReversalTable() : byte{} {
    for (uint32_t i = 0; i < 256; ++i) byte[i] = uint8_t(reverse_bits(i) >> 24);
  }
};
inline constexpr ByteReversalTable kByteReversal{};

// to_unit_float(reverse_bits(x)): the float keeps 24 bits, the reversal of x's low three
// bytes, so three byte lookups do what the full reversal's fifteen operations did.
inline float to_unit_float_reversed(uint32_t x) {
  const uint32_t r = uint32_t(kByteReversal.byte[x & 0xFF]) << 16 |
                     uint32_t(kByteReversal.byte[(x >> 8) & 0xFF]) << 8 | kByteReversal.byte[(x >> 16) & 0xFF];
  return float(r) * 0x1p-24f;
}

}  // namespace tessera
