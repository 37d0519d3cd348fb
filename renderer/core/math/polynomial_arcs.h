// acos and atan2 by polynomials over a math policy (math/math_policy.h), for one value and
// for the path stream's lanes alike: acos from math/polynomial_trig.h's asin, atan2 from
// Cephes' atanf kernel. Plain arithmetic, so the same bits on every CPU and in both forms,
// where libm's acosf/atan2f pick their variants at run time.
#pragma once

#include "math/polynomial_trig.h"

namespace tessera {

// acos of -1 <= x <= 1: acos |x| = 2 asin sqrt((1 - |x|) / 2) above 1/2 (no cancellation
// near the poles), pi/2 - asin |x| below; acos(-x) = pi - acos x.
template <class M>
inline typename M::F acos_signed(typename M::F x) {
  using F = typename M::F;
  const F a = M::abs(x);
  const auto high = a > 0.5f;
  const F half_arc = asin_unit<M>(M::sqrt(M::max(F{}, 0.5f * (1.0f - a))));
  const F acos_a = M::select(high, half_arc + half_arc, 1.5707963267948966f - asin_unit<M>(a));
  return M::select(x < 0.0f, 3.14159265358979f - acos_a, acos_a);
}

// atan2(y, x) in [-pi, pi]: Cephes' atanf kernel on min / max of |x| and |y| (in [0, 1],
// reduced about tan(pi/8)), then the octant. 0 at the origin.
template <class M>
inline typename M::F atan2_poly(typename M::F y, typename M::F x) {
  using F = typename M::F;
  const F ax = M::abs(x), ay = M::abs(y);
  const F hi = M::max(ax, ay), lo = M::min(ax, ay);
  const F a = M::select(hi > 0.0f, lo / hi, F{});
  const auto big = a > 0.414213562373095f;  // tan(pi/8)
  const F w = M::select(big, (a - 1.0f) / (a + 1.0f), a);
  const F z = w * w;
  F r = (((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z - 3.33329491539e-1f) * z * w + w;
  r = M::select(big, r + 0.785398163397448f, r);
  r = M::select(ay > ax, 1.5707963267948966f - r, r);
  r = M::select(x < 0.0f, 3.14159265358979f - r, r);
  return M::select(y < 0.0f, -r, r);
}

}  // namespace tessera
