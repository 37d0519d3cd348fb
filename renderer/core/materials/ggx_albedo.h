// Directional albedo of the GGX specular lobe with Schlick Fresnel, tabulated once.
// Schlick's F is linear in F0 (F = F0 (1 - w) + w), so the albedo splits into
// E(mu, alpha, F0) = F0 * scale(mu, alpha) + bias(mu, alpha). The layered BSDF gives the
// diffuse lobe exactly the energy the specular lobe does not reflect (Kelemen and
// Szirmay-Kalos 2001 style coupling), which makes a white Lambert-under-GGX surface pass
// a white furnace. The look-ups are written over a math policy (math/math_policy.h): one
// shading point and the path stream's lanes read the tables with the same arithmetic.
#pragma once

#include "math/math_policy.h"
#include "math/vec.h"

namespace tessera {

template <class M>
struct GgxAlbedoOf {
  typename M::F scale, bias;
  typename M::F at(typename M::F f0) const { return f0 * scale + bias; }
  typename M::V at(typename M::V f0) const { return {f0.x * scale + bias, f0.y * scale + bias, f0.z * scale + bias}; }
};
using GgxAlbedo = GgxAlbedoOf<ScalarMath>;

// The tables (built on first use): kMu cell-centred cosines by kRough end-point
// roughnesses (sqrt alpha), row-major by roughness; the averages per roughness.
struct GgxAlbedoTables {
  static constexpr int kMu = 32, kRough = 32;
  const float *scale, *bias, *avg_scale, *avg_bias;
};
const GgxAlbedoTables &ggx_albedo_tables();

namespace ggx_albedo_detail {
// Linear interpolation coordinate into a table of n cell-centred (or end-point) samples:
// the two entries and the weight of the second.
template <class M>
inline void locate(typename M::F x, int n, bool centred, typename M::Int *i0, typename M::Int *i1,
                   typename M::F *t) {
  using F = typename M::F;
  F f = centred ? x * float(n) - 0.5f : x * float(n - 1);
  f = M::min(F{} + float(n - 1), M::max(F{}, f));
  *i0 = M::truncate(f);
  *i1 = M::truncate(M::min(F{} + float(n - 1), f + 1.0f));
  *t = f - M::to_float(*i0);
}
template <class M>
inline typename M::F unit(typename M::F x) {
  using F = typename M::F;
  return M::min(F{} + 1.0f, M::max(F{}, x));
}
}  // namespace ggx_albedo_detail

// Albedo at cos(theta_o) = mu for GGX roughness alpha (the lanes of `m`).
template <class M>
inline GgxAlbedoOf<M> ggx_albedo(typename M::F mu, typename M::F alpha, typename M::Mask m) {
  using F = typename M::F;
  using Int = typename M::Int;
  namespace d = ggx_albedo_detail;
  const GgxAlbedoTables &tb = ggx_albedo_tables();
  constexpr int kMu = GgxAlbedoTables::kMu, kRough = GgxAlbedoTables::kRough;
  Int m0, m1, r0, r1;
  F tm, tr;
  d::locate<M>(d::unit<M>(mu), kMu, true, &m0, &m1, &tm);
  d::locate<M>(M::sqrt(d::unit<M>(alpha)), kRough, false, &r0, &r1, &tr);
  auto bilerp = [&](const float *a) {
    const F lo = M::gather(a, r0 * kMu + m0, m) * (1.0f - tm) + M::gather(a, r0 * kMu + m1, m) * tm;
    const F hi = M::gather(a, r1 * kMu + m0, m) * (1.0f - tm) + M::gather(a, r1 * kMu + m1, m) * tm;
    return lo * (1.0f - tr) + hi * tr;
  };
  return {bilerp(tb.scale), bilerp(tb.bias)};
}
// Cosine-weighted hemispherical average: 2 * integral of E(mu) mu dmu.
template <class M>
inline GgxAlbedoOf<M> ggx_average_albedo(typename M::F alpha, typename M::Mask m) {
  using F = typename M::F;
  using Int = typename M::Int;
  namespace d = ggx_albedo_detail;
  const GgxAlbedoTables &tb = ggx_albedo_tables();
  Int r0, r1;
  F tr;
  d::locate<M>(M::sqrt(d::unit<M>(alpha)), GgxAlbedoTables::kRough, false, &r0, &r1, &tr);
  return {M::gather(tb.avg_scale, r0, m) * (1.0f - tr) + M::gather(tb.avg_scale, r1, m) * tr,
          M::gather(tb.avg_bias, r0, m) * (1.0f - tr) + M::gather(tb.avg_bias, r1, m) * tr};
}

inline GgxAlbedo ggx_albedo(float mu, float alpha) { return ggx_albedo<ScalarMath>(mu, alpha, true); }
inline GgxAlbedo ggx_average_albedo(float alpha) { return ggx_average_albedo<ScalarMath>(alpha, true); }

}  // namespace tessera
