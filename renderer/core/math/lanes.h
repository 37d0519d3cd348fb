// Sixteen floats (or ints) processed by one instruction where the target has AVX-512,
// by two or four where it has less: GCC's vector extensions, with the few operations
// they lack. Every operation rounds exactly as its scalar form in math/vec.h does, in
// the same order, so a lane computes the bits a scalar path would (the build passes
// -ffp-contract=off, so no multiply-add is fused behind our back).
#pragma once

#include <cstdint>
#include <cstring>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "math/vec.h"

namespace tessera::lanes {

constexpr int kWidth = 16;
typedef float F __attribute__((vector_size(4 * kWidth)));
typedef int32_t I __attribute__((vector_size(4 * kWidth)));  // masks: -1 true, 0 false
typedef uint32_t U __attribute__((vector_size(4 * kWidth)));

inline F splat(float v) { return F{} + v; }
// kWidth values from memory and back (any alignment): Embree's packets are arrays.
inline F load(const float *x) {
  F v;
  std::memcpy(&v, x, sizeof v);
  return v;
}
inline U load(const uint32_t *x) {
  U v;
  std::memcpy(&v, x, sizeof v);
  return v;
}
inline void store(float *x, F v) { std::memcpy(x, &v, sizeof v); }
inline void store(uint32_t *x, U v) { std::memcpy(x, &v, sizeof v); }
inline U splat_u(uint32_t v) { return U{} + v; }
inline F select(I m, F a, F b) { return m ? a : b; }
inline U select(I m, U a, U b) { return m ? a : b; }
inline I select(I m, I a, I b) { return m ? a : b; }
// The lanes set in m as bits (lane i is bit i). One instruction with AVX-512 (the sign
// bits to a mask register); a loop of shifts elsewhere.
inline uint32_t bits(I m) {
#if defined(__AVX512F__)
  static_assert(kWidth == 16);
  __m512i v;
  std::memcpy(&v, &m, sizeof v);
  return _mm512_movepi32_mask(v);
#else
  uint32_t b = 0;
  for (int i = 0; i < kWidth; ++i) b |= uint32_t(m[i] & 1) << i;
  return b;
#endif
}
inline bool any(I m) { return bits(m) != 0; }
inline bool all(I m) { return bits(m) == (1U << kWidth) - 1; }
// 0, 1, ..., kWidth - 1.
inline I lane_index() {
  static_assert(kWidth == 16);
  return I{0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15};
}
// The mask whose lane i is bit i of b: bits()'s inverse.
inline I from_bits(uint32_t b) { return (I)(((splat_u(b) >> (U)lane_index()) & 1U) != 0); }
// values[0], values[1], ... on the lanes set in b, in lane order (0 elsewhere): one
// AVX-512 expand.
inline I expand(uint32_t b, I values) {
#if defined(__AVX512F__)
  __m512i v;
  std::memcpy(&v, &values, sizeof v);
  v = _mm512_maskz_expand_epi32(__mmask16(b), v);
  I out;
  std::memcpy(&out, &v, sizeof out);
  return out;
#else
  I out{};
  int next = 0;
  for (int i = 0; i < kWidth; ++i)
    if (b >> i & 1) out[i] = values[next++];
  return out;
#endif
}
// v[from[i]] on every lane (from[i] in [0, kWidth)).
inline F permute(F v, I from) { return __builtin_shuffle(v, from); }
inline U permute(U v, I from) { return __builtin_shuffle(v, (U)from); }
// fn(i) for each lane i set in m: no branch per lane, which matters where masks are random.
template <class Fn>
inline void for_each(uint32_t lane_bits, Fn &&fn) {
  for (uint32_t b = lane_bits; b; b &= b - 1) fn(__builtin_ctz(b));
}
template <class Fn>
inline void for_each(I m, Fn &&fn) {
  for_each(bits(m), fn);
}
// base[index[i]] on the lanes set in m, 0 on the others: one AVX-512 gather where the
// build has it, else a loop.
inline F gather(const float *base, I index, I m) {
#if defined(__AVX512F__)
  __m512i vindex;
  std::memcpy(&vindex, &index, sizeof vindex);
  const __m512 r = _mm512_mask_i32gather_ps(_mm512_setzero_ps(), __mmask16(bits(m)), vindex, base, 4);
  F out;
  std::memcpy(&out, &r, sizeof out);
  return out;
#else
  F out{};
  for_each(m, [&](int i) { out[i] = base[index[i]]; });
  return out;
#endif
}
// The same for 32-bit integers: a gather moves bits, whatever they mean.
inline I gather(const int32_t *base, I index, I m) {
  const F words = gather(reinterpret_cast<const float *>(base), index, m);
  I out;
  std::memcpy(&out, &words, sizeof out);
  return out;
}

inline F vsqrt(F x) {
  F r;
  for (int i = 0; i < kWidth; ++i) r[i] = __builtin_sqrtf(x[i]);
  return r;
}
inline F vabs(F x) {
  F r;
  for (int i = 0; i < kWidth; ++i) r[i] = __builtin_fabsf(x[i]);
  return r;
}
// std::max(a, b) and std::min(a, b): b when the comparison is false (NaN included).
inline F vmax(F a, F b) { return a < b ? b : a; }
inline F vmin(F a, F b) { return b < a ? b : a; }
inline F safe_sqrt(F x) { return vsqrt(vmax(splat(0.0f), x)); }
// float(x) for x < 2^24, as to_unit_float's shifted values are.
inline F to_float(U x) { return __builtin_convertvector(x, F); }
inline I is_finite(F x) {
  U bits;
  std::memcpy(&bits, &x, sizeof bits);
  return (I)((bits & 0x7f800000U) != 0x7f800000U);
}

struct V3 {
  F x, y, z;
};
inline V3 splat(Vec3 v) { return {splat(v.x), splat(v.y), splat(v.z)}; }
inline V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 operator-(V3 a) { return {-a.x, -a.y, -a.z}; }
inline V3 operator*(V3 a, V3 b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
inline V3 operator*(V3 a, F s) { return {a.x * s, a.y * s, a.z * s}; }
inline V3 operator/(V3 a, F s) { return a * (1.0f / s); }
inline F dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline F length(V3 a) { return vsqrt(dot(a, a)); }
inline F max_component(V3 a) { return vmax(a.x, vmax(a.y, a.z)); }
inline I is_black(V3 a) { return (a.x == 0) & (a.y == 0) & (a.z == 0); }
inline I is_finite(V3 a) { return is_finite(a.x) & is_finite(a.y) & is_finite(a.z); }
inline V3 vmax(V3 a, V3 b) { return {vmax(a.x, b.x), vmax(a.y, b.y), vmax(a.z, b.z)}; }
inline V3 vmin(V3 a, V3 b) { return {vmin(a.x, b.x), vmin(a.y, b.y), vmin(a.z, b.z)}; }
inline V3 select(I m, V3 a, V3 b) { return {select(m, a.x, b.x), select(m, a.y, b.y), select(m, a.z, b.z)}; }

// math/vec.h's difference_of_products (in double precision) and cross, lane by lane.
typedef double D __attribute__((vector_size(8 * kWidth)));
inline F difference_of_products(F a, F b, F c, F d) {
  const D ad = __builtin_convertvector(a, D), bd = __builtin_convertvector(b, D);
  const D cd = __builtin_convertvector(c, D), dd = __builtin_convertvector(d, D);
  return __builtin_convertvector(ad * bd - cd * dd, F);
}
inline V3 cross(V3 a, V3 b) {
  return {difference_of_products(a.y, b.z, a.z, b.y), difference_of_products(a.z, b.x, a.x, b.z),
          difference_of_products(a.x, b.y, a.y, b.x)};
}

inline float lane(F v, int i) { return v[i]; }
inline int32_t lane(I v, int i) { return v[i]; }
inline Vec3 lane(const V3 &v, int i) { return {v.x[i], v.y[i], v.z[i]}; }
// v with lane i set to x, kept in registers: a masked broadcast with AVX-512. (Writing
// one float of a vector in memory and reading the vector soon after stalls the CPU's
// store forwarding.)
inline F with_lane(F v, int i, float x) {
#if defined(__AVX512F__)
  __m512 r;
  std::memcpy(&r, &v, sizeof r);
  r = _mm512_mask_broadcastss_ps(r, __mmask16(1U << i), _mm_set_ss(x));
  std::memcpy(&v, &r, sizeof v);
#else
  v[i] = x;
#endif
  return v;
}
inline I with_lane(I v, int i, int32_t x) {
#if defined(__AVX512F__)
  __m512i r;
  std::memcpy(&r, &v, sizeof r);
  r = _mm512_mask_set1_epi32(r, __mmask16(1U << i), x);
  std::memcpy(&v, &r, sizeof v);
#else
  v[i] = x;
#endif
  return v;
}
inline V3 with_lane(V3 v, int i, Vec3 x) { return {with_lane(v.x, i, x.x), with_lane(v.y, i, x.y), with_lane(v.z, i, x.z)}; }

// Frame::from_normal, lane by lane.
struct Frame3 {
  V3 s, t, n;
  static Frame3 from_normal(V3 n) {
    F sign;
    for (int i = 0; i < kWidth; ++i) sign[i] = __builtin_copysignf(1.0f, n.z[i]);
    F a = -1.0f / (sign + n.z);
    F b = n.x * n.y * a;
    return {{1 + sign * n.x * n.x * a, sign * b, -sign * n.x}, {b, sign + n.y * n.y * a, -n.y}, n};
  }
  V3 to_local(V3 v) const { return {dot(v, s), dot(v, t), dot(v, n)}; }
  V3 to_world(V3 v) const { return s * v.x + t * v.y + n * v.z; }
};

// Bit reversal of each lane, as math/bits.h's reverse_bits. AVX-512 reverses each byte's
// nibbles by table lookups and the bytes by a shuffle (7 instructions, against 22 shifts
// and masks); the bits are the same.
inline U reverse_bits(U x) {
#if defined(__AVX512BW__)
  __m512i v;
  std::memcpy(&v, &x, sizeof v);
  // reversed(n) << 4 and reversed(n) for each nibble n, in every 128-bit block.
  const __m512i high = _mm512_set4_epi32(0xF070B030, 0xD0509010, 0xE060A020, 0xC0408000);
  const __m512i low = _mm512_set4_epi32(0x0F070B03, 0x0D050901, 0x0E060A02, 0x0C040800);
  const __m512i nibble = _mm512_set1_epi8(0x0F);
  const __m512i bytes_reversed =
      _mm512_or_si512(_mm512_shuffle_epi8(high, _mm512_and_si512(v, nibble)),
                      _mm512_shuffle_epi8(low, _mm512_and_si512(_mm512_srli_epi16(v, 4), nibble)));
  // Each 32-bit lane's bytes in reverse order.
  const __m512i order = _mm512_set4_epi32(0x0C0D0E0F, 0x08090A0B, 0x04050607, 0x00010203);
  v = _mm512_shuffle_epi8(bytes_reversed, order);
  std::memcpy(&x, &v, sizeof x);
  return x;
#else
  x = (x >> 24) | ((x >> 8) & 0xFF00U) | ((x << 8) & 0xFF0000U) | (x << 24);
  x = ((x >> 4) & 0x0F0F0F0FU) | ((x & 0x0F0F0F0FU) << 4);
  x = ((x >> 2) & 0x33333333U) | ((x & 0x33333333U) << 2);
  return ((x >> 1) & 0x55555555U) | ((x & 0x55555555U) << 1);
#endif
}

// math/math_policy.h's policy for the lanes: kWidth values at once. Where ScalarMath
// branches on one value, these select lane by lane.
struct LaneMath {
  using F = lanes::F;
  using Mask = lanes::I;
  using Int = lanes::I;
  using UInt = lanes::U;
  using V = lanes::V3;
  using Frame = lanes::Frame3;
  static F sqrt(F x) { return vsqrt(x); }
  static F abs(F x) { return vabs(x); }
  static F max(F a, F b) { return vmax(a, b); }
  static F min(F a, F b) { return vmin(a, b); }
  static Int truncate(F x) { return __builtin_convertvector(x, I); }
  static F to_float(Int i) { return __builtin_convertvector(i, F); }
  static F select(Mask m, F a, F b) { return lanes::select(m, a, b); }
  static V select(Mask m, V a, V b) { return lanes::select(m, a, b); }
  static Mask select(Mask m, Mask a, Mask b) { return lanes::select(m, a, b); }
  static UInt select(Mask m, UInt a, UInt b) { return lanes::select(m, a, b); }
  static Mask is_finite(F x) { return lanes::is_finite(x); }
  static Mask is_finite(V v) { return lanes::is_finite(v); }
  static Mask is_black(V v) { return lanes::is_black(v); }
  static bool any(Mask m) { return lanes::any(m); }
  static Mask and_not(Mask a, Mask b) { return a & ~b; }
  static F dot(V a, V b) { return lanes::dot(a, b); }
  static V cross(V a, V b) { return lanes::cross(a, b); }
  static F max_component(V v) { return lanes::max_component(v); }
  static F difference_of_products(F a, F b, F c, F d) { return lanes::difference_of_products(a, b, c, d); }
  static F gather(const float *base, Int index, Mask m) { return lanes::gather(base, index, m); }
  static Int gather(const int32_t *base, Int index, Mask m) { return lanes::gather(base, index, m); }
  static UInt reverse_bits(UInt x) { return lanes::reverse_bits(x); }
  static F to_unit_float_reversed(UInt x) { return lanes::to_float(lanes::reverse_bits(x) >> 8) * 0x1p-24f; }
};

}  // namespace tessera::lanes
