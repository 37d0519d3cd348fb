// sin, cos and asin by polynomials (Cephes' single-precision kernels, within a few ulps),
// written once over a math policy (math/math_policy.h) for one value and for the lanes.
// Plain arithmetic, so the same bits on every CPU and in both forms, where libm's
// sinf/asinf pick an FMA or an SSE variant at run time.
#pragma once

#include "math/math_policy.h"

namespace tessera {

// sin and cos of |a| <= pi/4 (Cephes' sinf/cosf kernels). T is float or a vector of them.
template <class T>
inline void sincos_quarter_turn(T a, T *s, T *c) {
  const T z = a * a;
  *s = ((-1.9515295891e-4f * z + 8.3321608736e-3f) * z - 1.6666654611e-1f) * z * a + a;
  *c = ((2.443315711809948e-5f * z - 1.388731625493765e-3f) * z + 4.166664568298827e-2f) * z * z - 0.5f * z + 1.0f;
}

// sin and cos of 0 <= x < 2^20: x reduced to r in [-pi/4, pi/4] plus an even number q of
// eighth turns (Cody-Waite, pi/4 in three parts), then the quarter-turn kernels.
template <class M>
inline void sincos_nonnegative(typename M::F x, typename M::F *s, typename M::F *c) {
  using F = typename M::F;
  using Int = typename M::Int;
  Int q = M::truncate(x * 1.27323954473516f);  // 4 / pi
  q = q + (q & 1);
  const F y = M::to_float(q);
  const F r = ((x - y * 0.78515625f) - y * 2.4187564849853515625e-4f) - y * 3.77489497744594108e-8f;
  F sr, cr;
  sincos_quarter_turn(r, &sr, &cr);
  q = q & 7;  // 0, 2, 4 or 6 eighth turns: x = r + q pi/4
  const auto swap = (q == 2) | (q == 6);
  const F sin_abs = M::select(swap, cr, sr), cos_abs = M::select(swap, sr, cr);
  *s = M::select((q == 4) | (q == 6), -sin_abs, sin_abs);
  *c = M::select((q == 2) | (q == 4), -cos_abs, cos_abs);
}

// asin of 0 <= x <= 1 (Cephes' asinf): a polynomial in x^2 below 1/2, and
// asin x = pi/2 - 2 asin sqrt((1 - x) / 2) above.
template <class M>
inline typename M::F asin_unit(typename M::F x) {
  using F = typename M::F;
  const auto high = x > 0.5f;
  const F z = M::select(high, 0.5f * (1.0f - x), x * x);
  const F r = M::select(high, M::sqrt(z), x);
  const F p = ((((4.2163199048e-2f * z + 2.4181311049e-2f) * z + 4.5470025998e-2f) * z + 7.4953002686e-2f) * z +
               1.6666752422e-1f) * z * r + r;
  return M::select(high, 1.5707963267948966f - (p + p), p);
}

}  // namespace tessera
