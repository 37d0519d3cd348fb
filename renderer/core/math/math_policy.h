// The math policy of one path: code written once over a policy M runs on one value with
// ScalarMath (here) and on the path stream's 16 lanes with lanes::LaneMath (math/lanes.h),
// as Mitsuba 3 compiles one implementation for its scalar and its vector backends. Both
// policies round every operation alike, so a template computes the same bits either way
// (tests/core/test_path_stream.py).
//
// A policy names the types (F floats, Mask comparisons, Int and UInt 32-bit integers, V
// 3-vectors, Frame orthonormal bases) and the operations that operators lack. Constants
// are written F{} + c, which broadcasts on the lanes. Templates compute every branch and
// select by masks; on one value the selects are branches the compiler keeps or folds.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "math/bits.h"
#include "math/vec.h"

namespace tessera {

struct ScalarMath {
  using F = float;
  using Mask = bool;
  using Int = int32_t;
  using UInt = uint32_t;
  using V = Vec3;
  using Frame = tessera::Frame;
  static F sqrt(F x) { return std::sqrt(x); }
  static F abs(F x) { return std::fabs(x); }
  // std::max(a, b) and std::min(a, b): b when the comparison is false (NaN included).
  static F max(F a, F b) { return std::max(a, b); }
  static F min(F a, F b) { return std::min(a, b); }
  static Int truncate(F x) { return Int(x); }
  static F to_float(Int i) { return float(i); }
  static F select(Mask m, F a, F b) { return m ? a : b; }
  static V select(Mask m, V a, V b) { return m ? a : b; }
  static Mask select(Mask m, Mask a, Mask b) { return m ? a : b; }
  static UInt select(Mask m, UInt a, UInt b) { return m ? a : b; }
  static Mask is_finite(F x) { return std::isfinite(x); }
  static Mask is_finite(V v) { return tessera::is_finite(v); }
  static Mask is_black(V v) { return tessera::is_black(v); }
  static bool any(Mask m) { return m; }
  static Mask and_not(Mask a, Mask b) { return a && !b; }
  static F dot(V a, V b) { return tessera::dot(a, b); }
  static V cross(V a, V b) { return tessera::cross(a, b); }
  static F max_component(V v) { return tessera::max_component(v); }
  static F difference_of_products(F a, F b, F c, F d) { return tessera::difference_of_products(a, b, c, d); }
  // base[index], for arrays the lanes gather from (a mask says which lanes read).
  static F gather(const float *base, Int index, Mask) { return base[index]; }
  static Int gather(const int32_t *base, Int index, Mask) { return base[index]; }
  static UInt reverse_bits(UInt x) { return tessera::reverse_bits(x); }
  static F to_unit_float_reversed(UInt x) { return tessera::to_unit_float_reversed(x); }
};

}  // namespace tessera
