// A DomeLight's lat-long map over a math policy (math/math_policy.h): the
// parameterisation, the bilinear lookup and the search of its sampling distribution
// (lights/light_texture.h), written once for one point (dome.cpp, light_texture.cpp) and
// for the path stream's lanes (integrator/lane_lights.cpp), which gather per lane what
// one point reads: so the same bits. Sines, cosines and arcs by polynomials.
//
// The parameterisation (UsdLux DomeLight, the OpenEXR lat-long convention): in the
// dome's own frame, latitude +pi/2 (image top, t = 0) is +Y, longitude +pi at s = 0
// decreasing to -pi at s = 1; latitude 0, longitude 0 is +Z and longitude pi/2 is +X.
// Texel edges span the range (texel centres at (i + 0.5) / width).
#pragma once

#include <type_traits>

#include "lights/light_texture.h"
#include "math/math_policy.h"
#include "math/polynomial_arcs.h"

namespace tessera {

// The direction of (s, t) in [0,1]^2, with sin(theta): longitude pi (1 - 2 s) has the
// sine of 2 pi s and minus its cosine.
template <class M>
inline typename M::V latlong_direction(typename M::F s, typename M::F t, typename M::F *sin_theta) {
  typename M::F st, ct, sl, cl;
  sincos_nonnegative<M>(kPi * t, &st, &ct);
  sincos_nonnegative<M>((2.0f * kPi) * s, &sl, &cl);
  *sin_theta = st;
  return {st * sl, ct, -(st * cl)};
}

// (s, t) of the direction d (s in [0, 1)).
template <class M>
inline void latlong_coordinates(typename M::V d, typename M::F *s, typename M::F *t) {
  using F = typename M::F;
  const F y = M::max(F{} - 1.0f, M::min(F{} + 1.0f, d.y));
  const F lon = atan2_poly<M>(d.x, d.z);
  F u = 0.5f - lon * (0.5f * kInvPi);
  u = M::select(u >= 1.0f, u - 1.0f, u);
  *s = M::select(u < 0.0f, u + 1.0f, u);
  *t = acos_signed<M>(y) * kInvPi;
}

namespace latlong_detail {

// m ? a : b for integers (a policy's Mask is its Int on the lanes).
template <class M>
inline typename M::Int select_int(typename M::Mask m, typename M::Int a, typename M::Int b) {
  if constexpr (std::is_same_v<typename M::Mask, bool>)
    return m ? a : b;
  else
    return M::select(m, a, b);
}

template <class M>
inline typename M::Int clamp_int(typename M::Int x, int lo, int hi) {
  using Int = typename M::Int;
  return select_int<M>(x < lo, Int{} + lo, select_int<M>(x > hi, Int{} + hi, x));
}

// The cell of u in the CDF of n cells at cdf[first..first + n] (first may differ by
// lane; cdf[first] = 0 <= u): the last cdf[k] <= u (the cell std::upper_bound finds,
// never an empty one), by a branch-free binary search of the same steps on every lane;
// with the offset of u in the cell, in [0, 1), and the cell's density over [0, 1).
template <class M>
inline typename M::Int sample_cdf(const float *cdf, typename M::Int first, int n, typename M::F u,
                                  typename M::Mask active, typename M::F *offset, typename M::F *pdf) {
  using F = typename M::F;
  using Int = typename M::Int;
  Int at = first;
  for (int len = n + 1; len > 1;) {
    const int half = len / 2;
    at = select_int<M>(M::gather(cdf, at + half, active) <= u, at + half, at);
    len -= half;
  }
  const Int i = clamp_int<M>(at - first, 0, n - 1);
  const F c0 = M::gather(cdf, first + i, active), c1 = M::gather(cdf, first + i + 1, active);
  const F width = c1 - c0;
  const F du = M::select(width > 0.0f, (u - c0) / width, F{} + 0.5f);
  *offset = M::min(M::max(F{}, du), F{} + 0x1.fffffep-1f);
  *pdf = width * float(n);
  return i;
}

}  // namespace latlong_detail

// Distribution2D::sample: a point (s, t) of [0,1)^2 for (ux, uy) (uy picks the row, ux
// the cell in it), with its density, on the lanes of `active`.
template <class M>
inline void sample_distribution(const Distribution2D &dist, typename M::F ux, typename M::F uy,
                                typename M::Mask active, typename M::F *s, typename M::F *t, typename M::F *pdf) {
  using F = typename M::F;
  using Int = typename M::Int;
  const int n_u = dist.n_u(), n_v = dist.n_v();
  F dv, du, pdf_v, pdf_u;
  const Int j = latlong_detail::sample_cdf<M>(dist.marginal_cdf(), Int{}, n_v, uy, active, &dv, &pdf_v);
  const Int i =
      latlong_detail::sample_cdf<M>(dist.conditional_cdf(), j * (n_u + 1), n_u, ux, active, &du, &pdf_u);
  *pdf = pdf_v * pdf_u;
  *s = (M::to_float(i) + du) / float(n_u);
  *t = (M::to_float(j) + dv) / float(n_v);
}

// Distribution2D::pdf: the density at (s, t).
template <class M>
inline typename M::F distribution_pdf(const Distribution2D &dist, typename M::F s, typename M::F t,
                                      typename M::Mask active) {
  using F = typename M::F;
  using Int = typename M::Int;
  const int n_u = dist.n_u(), n_v = dist.n_v();
  const Int i = M::truncate(M::min(M::max(F{}, s * float(n_u)), F{} + float(n_u - 1)));
  const Int j = M::truncate(M::min(M::max(F{}, t * float(n_v)), F{} + float(n_v - 1)));
  const Int cell = j * (n_u + 1) + i;
  const float *marginal = dist.marginal_cdf(), *conditional = dist.conditional_cdf();
  return (M::gather(marginal, j + 1, active) - M::gather(marginal, j, active)) * float(n_v) *
         (M::gather(conditional, cell + 1, active) - M::gather(conditional, cell, active)) * float(n_u);
}

// LightTexture::lookup(s, t, true) for 0 <= s <= 1 (other s are wrapped by one turn and
// clamped), on the lanes of `active`.
template <class M>
inline typename M::V latlong_lookup(const LightTexture &tex, typename M::F s, typename M::F t,
                                    typename M::Mask active) {
  using F = typename M::F;
  using Int = typename M::Int;
  using V = typename M::V;
  using latlong_detail::clamp_int;
  using latlong_detail::select_int;
  const int width = tex.width(), height = tex.height();
  F x = s * float(width) - 0.5f, y = t * float(height) - 0.5f;
  const typename M::Mask finite = (M::abs(x) < 1e7f) & (M::abs(y) < 1e7f);
  x = M::select(finite, x, F{});
  y = M::select(finite, y, F{});
  // floor, exact for |x| < 2^23.
  const F tx = M::to_float(M::truncate(x)), ty = M::to_float(M::truncate(y));
  const F fx = M::select(tx > x, tx - 1.0f, tx), fy = M::select(ty > y, ty - 1.0f, ty);
  const F ax = x - fx, ay = y - fy;
  Int i0 = M::truncate(fx), i1 = i0 + 1;
  i0 = clamp_int<M>(select_int<M>(i0 < 0, i0 + width, i0), 0, width - 1);
  i1 = clamp_int<M>(select_int<M>(i1 >= width, i1 - width, i1), 0, width - 1);
  const Int j = M::truncate(fy);
  const Int r0 = clamp_int<M>(j, 0, height - 1) * width, r1 = clamp_int<M>(j + 1, 0, height - 1) * width;
  const float *texels = tex.texels().data();
  auto rgb = [&](Int k) {
    const Int at = k * 3;
    return V{M::gather(texels, at, active), M::gather(texels, at + 1, active), M::gather(texels, at + 2, active)};
  };
  const V top = rgb(r0 + i0) * (1.0f - ax) + rgb(r0 + i1) * ax;
  const V bottom = rgb(r1 + i0) * (1.0f - ax) + rgb(r1 + i1) * ax;
  return M::select(finite, top * (1.0f - ay) + bottom * ay, V{});
}

}  // namespace tessera
