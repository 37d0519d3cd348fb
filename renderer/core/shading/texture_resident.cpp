#include "shading/texture_resident.h"

#include <Imath/half.h>
#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace tessera {

namespace {

// OpenImageIO's wrap functions (texturesys.cpp): the texel index a coordinate reads, or
// false where it reads black. Inlined, with the common case (inside the level, where
// every mode is the identity) first: as a call it took a third of the lookups' time.
__attribute__((always_inline)) inline bool wrap(int &coord, int width, ResidentTexture::Wrap mode) {
  if (unsigned(coord) < unsigned(width)) return true;
  switch (mode) {
    case ResidentTexture::Wrap::black: return coord >= 0 && coord < width;
    case ResidentTexture::Wrap::clamp:
      coord = std::clamp(coord, 0, width - 1);
      return true;
    case ResidentTexture::Wrap::periodic:
      coord %= width;
      if (coord < 0) coord += width;
      return true;
    case ResidentTexture::Wrap::mirror: {
      coord = coord < 0 ? -coord - 1 : coord;
      const int iter = coord / width;
      coord -= iter * width;
      if (iter & 1) coord = width - 1 - coord;
      return true;
    }
  }
  return false;
}

// s * width - 0.5 split into its floor and fraction, as OIIO's st_to_texel does; bounded
// so that the integer conversion is defined for any finite s.
__attribute__((always_inline)) inline void to_texel(float s, int width, int *i, float *frac) {
  float x = s * float(width) + -0.5f;
  x = std::clamp(x, -1.0e9f, 1.0e9f);
  const float f = std::floor(x);
  *i = int(f);
  *frac = x - f;
}

// The element types of ResidentTexture::Format: one element as float, as the
// TextureSystem converts its tiles' texels (texturesys.cpp: code * (1/255) or
// * (1/65535), not code / 255, which rounds differently for half the codes).
struct U8 {
  static float get(const uint8_t *p) { return float(*p) * (1.0f / 255.0f); }
};
struct U16 {
  static float get(const uint8_t *p) {
    uint16_t v;
    std::memcpy(&v, p, 2);
    return float(v) * (1.0f / 65535.0f);
  }
};
struct F16 {
  static float get(const uint8_t *p) {
    uint16_t v;
    std::memcpy(&v, p, 2);
    return imath_half_to_float(v);
  }
};
struct F32 {
  static float get(const uint8_t *p) {
    float v;
    std::memcpy(&v, p, 4);
    return v;
  }
};
template <class T> constexpr size_t kSize = 1;
template <> constexpr size_t kSize<U16> = 2;
template <> constexpr size_t kSize<F16> = 2;
template <> constexpr size_t kSize<F32> = 4;

// Zeros for texels that black wrap puts outside the image (4 float-sized elements).
alignas(16) const uint8_t kBlack[16] = {};

// Four channels as one vector (SSE on the baseline build, the low lane of AVX-512's).
typedef float F4 __attribute__((vector_size(16)));

// 4 elements from p as float (a texel's channels and what follows them), converted as
// T::get does one element: integer codes exactly to float, then the same product.
template <class T>
__attribute__((always_inline)) inline F4 load4(const uint8_t *p);
template <>
__attribute__((always_inline)) inline F4 load4<U8>(const uint8_t *p) {
  typedef uint8_t B4 __attribute__((vector_size(4)));
  B4 b;
  std::memcpy(&b, p, sizeof b);
  return __builtin_convertvector(b, F4) * (1.0f / 255.0f);
}
template <>
__attribute__((always_inline)) inline F4 load4<U16>(const uint8_t *p) {
  typedef uint16_t S4 __attribute__((vector_size(8)));
  S4 v;
  std::memcpy(&v, p, sizeof v);
  return __builtin_convertvector(v, F4) * (1.0f / 65535.0f);
}
template <>
__attribute__((always_inline)) inline F4 load4<F16>(const uint8_t *p) {
#ifdef __F16C__
  return F4(_mm_cvtph_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i *>(p))));
#else
  return F4{F16::get(p), F16::get(p + 2), F16::get(p + 4), F16::get(p + 6)};
#endif
}
template <>
__attribute__((always_inline)) inline F4 load4<F32>(const uint8_t *p) {
  F4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

// The bilinear value at (s, t) of `level`, 4 channels (OIIO's bilerp: lerp of lerps, so
// a constant level comes back exactly).
template <class T>
__attribute__((always_inline)) inline F4 bilinear(const ResidentTexture::Level &level, int channels,
                                                  ResidentTexture::Wrap ws, ResidentTexture::Wrap wt, float s,
                                                  float t) {
  int i0, j0;
  float fs, ft;
  to_texel(s, level.width, &i0, &fs);
  to_texel(t, level.height, &j0, &ft);
  int i1 = i0 + 1, j1 = j0 + 1;
  const bool vi0 = wrap(i0, level.width, ws), vi1 = wrap(i1, level.width, ws);
  const bool vj0 = wrap(j0, level.height, wt), vj1 = wrap(j1, level.height, wt);
  const size_t n = size_t(channels), w = size_t(level.width);
  const uint8_t *base = level.texels.data();
  auto texel = [&](bool valid_i, int i, bool valid_j, int j) {
    return load4<T>(valid_i && valid_j ? base + (size_t(j) * w + size_t(i)) * n * kSize<T> : kBlack);
  };
  const F4 p00 = texel(vi0, i0, vj0, j0), p01 = texel(vi1, i1, vj0, j0);
  const F4 p10 = texel(vi0, i0, vj1, j1), p11 = texel(vi1, i1, vj1, j1);
  const F4 top = (1 - fs) * p00 + fs * p01, bottom = (1 - fs) * p10 + fs * p11;
  return (1 - ft) * top + ft * bottom;
}

}  // namespace

ResidentTexture::ResidentTexture(std::vector<Level> levels, int channels, Format format, Wrap wrap_s, Wrap wrap_t)
    : levels_(std::move(levels)), channels_(channels), format_(format), wrap_s_(wrap_s), wrap_t_(wrap_t) {
  for (const Level &l : levels_) {
    if (l.texels.size() < level_bytes(l.width, l.height, channels, format))
      throw std::invalid_argument("a resident texture level is shorter than its size");
    bytes_ += size_t(l.width) * size_t(l.height) * size_t(channels) * element_size(format);
  }
}

template <class T>
void ResidentTexture::closest_as(float s, float t, float out[4]) const {
  const Level &level = levels_[0];
  int i, j;
  float fs, ft;
  to_texel(s, level.width, &i, &fs);
  to_texel(t, level.height, &j, &ft);
  if (fs > 0.5f) ++i;
  if (ft > 0.5f) ++j;
  const bool valid = wrap(i, level.width, wrap_s_) & wrap(j, level.height, wrap_t_);
  const uint8_t *p =
      level.texels.data() + (size_t(j) * size_t(level.width) + size_t(i)) * size_t(channels_) * kSize<T>;
  for (int c = 0; c < channels_; ++c) out[c] = valid ? T::get(p + size_t(c) * kSize<T>) : 0.0f;
}

template <class T>
void ResidentTexture::lookup_as(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, bool anisotropic,
                                float out[4]) const {
  const float w0 = float(levels_[0].width), h0 = float(levels_[0].height);
  // The footprint's two axes in texels of the finest level.
  const float ax = dsdx * w0, ay = dtdx * h0, bx = dsdy * w0, by = dtdy * h0;
  const float la = std::sqrt(ax * ax + ay * ay), lb = std::sqrt(bx * bx + by * by);
  const bool a_major = la >= lb;
  const float major = a_major ? la : lb, minor = a_major ? lb : la;
  const float ms = a_major ? dsdx : dsdy, mt = a_major ? dtdx : dtdy;
  // One probe: the level of the footprint's mean width (geometric).
  float width = std::sqrt(major * minor);
  int probes = 1;
  if (anisotropic) {
    // At most 8 probes: a thinner footprint is widened to an eighth of its length.
    width = std::max(minor, major * 0.125f);
    if (width > 0) probes = std::clamp(int(std::ceil(major / width - 1e-3f)), 1, 8);
  }
  const int last = int(levels_.size()) - 1;
  // The level where the filter width is one texel, and the weight of the coarser one.
  const float lod = width > 0 ? std::log2(width) : -1.0f;
  int l0 = 0;
  float f = 0;
  if (!(lod > 0)) {
    l0 = 0;
  } else if (!(lod < float(last))) {
    l0 = last;
  } else {
    l0 = int(lod);
    f = lod - float(l0);
  }
  const Level &fine = levels_[size_t(l0)];
  const Level &coarse = levels_[size_t(std::min(l0 + 1, last))];
  // Probes summed, then divided: a constant comes back exactly (as a lerp of equal values).
  F4 acc = {0, 0, 0, 0};
  for (int k = 0; k < probes; ++k) {
    const float off = probes == 1 ? 0.0f : (float(k) + 0.5f) / float(probes) - 0.5f;
    const float ps = s + off * ms, pt = t + off * mt;
    F4 a = bilinear<T>(fine, channels_, wrap_s_, wrap_t_, ps, pt);
    if (f > 0) a = (1 - f) * a + f * bilinear<T>(coarse, channels_, wrap_s_, wrap_t_, ps, pt);
    acc += a;
  }
  if (probes > 1) acc /= float(probes);
  for (int c = 0; c < channels_; ++c) out[c] = acc[c];
}

void ResidentTexture::lookup(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, bool anisotropic,
                             bool point, float out[4]) const {
  switch (format_) {
    case Format::u8:
      return point ? closest_as<U8>(s, t, out) : lookup_as<U8>(s, t, dsdx, dtdx, dsdy, dtdy, anisotropic, out);
    case Format::u16:
      return point ? closest_as<U16>(s, t, out) : lookup_as<U16>(s, t, dsdx, dtdx, dsdy, dtdy, anisotropic, out);
    case Format::f16:
      return point ? closest_as<F16>(s, t, out) : lookup_as<F16>(s, t, dsdx, dtdx, dsdy, dtdy, anisotropic, out);
    case Format::f32:
      return point ? closest_as<F32>(s, t, out) : lookup_as<F32>(s, t, dsdx, dtdx, dsdy, dtdy, anisotropic, out);
  }
}

}  // namespace tessera
