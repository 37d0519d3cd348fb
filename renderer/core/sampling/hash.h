// Integer hashes used to decorrelate pixels, dimensions and frames.
#pragma once

#include <cstdint>
#include <cstring>

namespace tessera {

// "lowbias32" by Chris Wellons: a fast 32-bit finalizer with low avalanche bias. U is
// uint32_t or a vector of them (math/lanes.h): the path stream hashes 16 at once.
template <class U>
inline U hash_u32(U x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

template <class U>
inline U hash_combine(U seed, U v) {
  return hash_u32(seed ^ (v + 0x9e3779b9U + (seed << 6) + (seed >> 2)));
}

inline uint32_t float_bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  return u;
}

}  // namespace tessera
