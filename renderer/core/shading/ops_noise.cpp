// MaterialX's noises, after its reference implementation (libraries/stdlib/genglsl/lib/
// mx_noise.glsl, itself OSL's oslnoise.h): Perlin gradient noise in 2-D and 3-D with
// Jenkins' lookup3 hash, fractal (fBm) sums of it, cell noise and Worley noise. The same
// integer hashes and the same constants, so a MaterialX graph gives the pattern other
// renderers give. The results carry no derivatives (nothing filters a noise).
#include <cmath>

#include "shading/ops.h"

namespace tessera {

namespace {

using u32 = uint32_t;

struct F3 {
  float x, y, z;
};

u32 rotl32(u32 x, int k) { return (x << k) | (x >> (32 - k)); }

void bjmix(u32 &a, u32 &b, u32 &c) {
  a -= c, a ^= rotl32(c, 4), c += b;
  b -= a, b ^= rotl32(a, 6), a += c;
  c -= b, c ^= rotl32(b, 8), b += a;
  a -= c, a ^= rotl32(c, 16), c += b;
  b -= a, b ^= rotl32(a, 19), a += c;
  c -= b, c ^= rotl32(b, 4), b += a;
}

u32 bjfinal(u32 a, u32 b, u32 c) {
  c ^= b, c -= rotl32(b, 14);
  a ^= c, a -= rotl32(c, 11);
  b ^= a, b -= rotl32(a, 25);
  c ^= b, c -= rotl32(b, 16);
  a ^= c, a -= rotl32(c, 4);
  b ^= a, b -= rotl32(a, 14);
  c ^= b, c -= rotl32(b, 24);
  return c;
}

constexpr u32 seed(u32 len) { return 0xdeadbeefu + (len << 2u) + 13u; }

u32 hash(int x, int y) {
  u32 a = seed(2), b = a, c = a;
  a += u32(x), b += u32(y);
  return bjfinal(a, b, c);
}
u32 hash(int x, int y, int z) {
  u32 a = seed(3), b = a, c = a;
  a += u32(x), b += u32(y), c += u32(z);
  return bjfinal(a, b, c);
}

float bits_to_01(u32 bits) { return float(bits) / float(0xffffffffu); }
float fade(float t) { return t * t * t * (t * (t * 6 - 15) + 10); }
int floor_int(float x) { return int(std::floor(x)); }
float floorfrac(float x, int *i) {
  *i = floor_int(x);
  return x - float(*i);
}
float negate_if(float v, bool b) { return b ? -v : v; }

float gradient(u32 h, float x, float y) {
  h &= 7u;
  const float u = h < 4u ? x : y, v = 2.0f * (h < 4u ? y : x);
  return negate_if(u, h & 1u) + negate_if(v, h & 2u);
}
float gradient(u32 h, float x, float y, float z) {
  h &= 15u;
  const float u = h < 8u ? x : y;
  const float v = h < 4u ? y : ((h == 12u || h == 14u) ? x : z);
  return negate_if(u, h & 1u) + negate_if(v, h & 2u);
}

float bilerp(float v0, float v1, float v2, float v3, float s, float t) {
  const float s1 = 1 - s;
  return (1 - t) * (v0 * s1 + v1 * s) + t * (v2 * s1 + v3 * s);
}
float trilerp(const float *v, float s, float t, float r) {
  const float s1 = 1 - s, t1 = 1 - t, r1 = 1 - r;
  return r1 * (t1 * (v[0] * s1 + v[1] * s) + t * (v[2] * s1 + v[3] * s)) +
         r * (t1 * (v[4] * s1 + v[5] * s) + t * (v[6] * s1 + v[7] * s));
}

// Channel `channel` of the hash: -1 the whole hash (float noise), 0..2 its byte (vec3 noise).
u32 pick(u32 h, int channel) { return channel < 0 ? h : (h >> (8 * channel)) & 0xFFu; }

float perlin(float px, float py, int channel) {
  int X, Y;
  const float fx = floorfrac(px, &X), fy = floorfrac(py, &Y);
  const float r = bilerp(gradient(pick(hash(X, Y), channel), fx, fy),
                         gradient(pick(hash(X + 1, Y), channel), fx - 1, fy),
                         gradient(pick(hash(X, Y + 1), channel), fx, fy - 1),
                         gradient(pick(hash(X + 1, Y + 1), channel), fx - 1, fy - 1), fade(fx), fade(fy));
  return 0.6616f * r;
}

float perlin(F3 p, int channel) {
  int X, Y, Z;
  const float fx = floorfrac(p.x, &X), fy = floorfrac(p.y, &Y), fz = floorfrac(p.z, &Z);
  float v[8];
  for (int k = 0; k < 8; ++k) {
    const int i = k & 1, j = (k >> 1) & 1, l = k >> 2;
    v[k] = gradient(pick(hash(X + i, Y + j, Z + l), channel), fx - float(i), fy - float(j), fz - float(l));
  }
  return 0.9820f * trilerp(v, fade(fx), fade(fy), fade(fz));
}

// mx_perlin_noise_float / _vec3 and the vec2 / vec4 forms of mx_noise{2,3}d: xyz from the
// vec3 noise, w from the float noise at p + (19, 73[, 29]); width 1 is the float noise.
void perlin_n(F3 p, bool three_d, int width, float *out) {
  auto noise = [&](F3 q, int channel) { return three_d ? perlin(q, channel) : perlin(q.x, q.y, channel); };
  if (width == 1) {
    out[0] = noise(p, -1);
    return;
  }
  for (int c = 0; c < 3; ++c) out[c] = noise(p, c);
  if (width == 4) out[3] = noise(three_d ? F3{p.x + 19, p.y + 73, p.z + 29} : F3{p.x + 19, p.y + 73, 0}, -1);
}

// mx_fractal{2,3}d_noise_*: octaves of perlin, amplitude x diminish, p x lacunarity; the vec2
// form is (float, float at p + (19, 193[, 17])), the vec4 form (vec3, float there).
void fractal_n(F3 p, bool three_d, int width, int octaves, float lacunarity, float diminish, float *out) {
  auto sum = [&](F3 q, int channel) {
    float r = 0, a = 1;
    for (int i = 0; i < octaves; ++i) {
      r += a * (three_d ? perlin(q, channel) : perlin(q.x, q.y, channel));
      a *= diminish;
      q = {q.x * lacunarity, q.y * lacunarity, q.z * lacunarity};
    }
    return r;
  };
  const F3 shifted = three_d ? F3{p.x + 19, p.y + 193, p.z + 17} : F3{p.x + 19, p.y + 193, 0};
  if (width == 1) {
    out[0] = sum(p, -1);
  } else if (width == 2) {
    out[0] = sum(p, -1), out[1] = sum(shifted, -1);
  } else {
    for (int c = 0; c < 3; ++c) out[c] = sum(p, c);
    if (width == 4) out[3] = sum(shifted, -1);
  }
}

// mx_cell_noise_vec3 of a 2-D or 3-D point.
F3 cell3(F3 p, bool three_d) {
  const int ix = floor_int(p.x), iy = floor_int(p.y);
  if (!three_d)
    return {bits_to_01(hash(ix, iy, 0)), bits_to_01(hash(ix, iy, 1)), bits_to_01(hash(ix, iy, 2))};
  const int iz = floor_int(p.z);
  u32 a = seed(4), b = a, c = a;
  a += u32(ix), b += u32(iy), c += u32(iz);
  bjmix(a, b, c);
  return {bits_to_01(bjfinal(a, b, c)), bits_to_01(bjfinal(a + 1u, b, c)), bits_to_01(bjfinal(a + 2u, b, c))};
}

float cell1(F3 p, bool three_d) {
  return three_d ? bits_to_01(hash(floor_int(p.x), floor_int(p.y), floor_int(p.z)))
                 : bits_to_01(hash(floor_int(p.x), floor_int(p.y)));
}

// mx_worley_noise_*: the nearest `width` feature-point distances (squared, then the square
// root for metric 0; 2 Manhattan, 3 Chebyshev), or style 1: the cell noise of the
// nearest feature point.
void worley_n(F3 p, bool three_d, int width, float jitter, int style, int metric, float *out) {
  int X, Y, Z = 0;
  const F3 local{floorfrac(p.x, &X), floorfrac(p.y, &Y), three_d ? floorfrac(p.z, &Z) : 0.f};
  float d[3] = {1e6f, 1e6f, 1e6f};
  F3 minpos{0, 0, 0};
  const int zr = three_d ? 1 : 0;
  for (int x = -1; x <= 1; ++x)
    for (int y = -1; y <= 1; ++y)
      for (int z = -zr; z <= zr; ++z) {
        F3 off = cell3(F3{float(x + X), float(y + Y), float(z + Z)}, three_d);
        off = {(off.x - 0.5f) * jitter + 0.5f, (off.y - 0.5f) * jitter + 0.5f, (off.z - 0.5f) * jitter + 0.5f};
        const F3 cell{float(x) + off.x, float(y) + off.y, three_d ? float(z) + off.z : 0.f};
        const F3 diff{cell.x - local.x, cell.y - local.y, cell.z - local.z};
        float dist;
        if (metric == 2)
          dist = std::fabs(diff.x) + std::fabs(diff.y) + std::fabs(diff.z);
        else if (metric == 3)
          dist = std::fmax(std::fmax(std::fabs(diff.x), std::fabs(diff.y)), std::fabs(diff.z));
        else
          dist = diff.x * diff.x + diff.y * diff.y + diff.z * diff.z;
        if (dist < d[0]) {
          d[2] = d[1], d[1] = d[0], d[0] = dist;
          minpos = diff;
        } else if (dist < d[1]) {
          d[2] = d[1], d[1] = dist;
        } else if (dist < d[2]) {
          d[2] = dist;
        }
      }
  if (style == 1) {
    const F3 q{minpos.x + p.x, minpos.y + p.y, minpos.z + p.z};
    if (width == 1) {
      out[0] = cell1(q, three_d);
    } else {
      const F3 c = cell3(q, three_d);
      out[0] = c.x, out[1] = c.y, out[2] = c.z;
    }
    return;
  }
  for (int c = 0; c < width && c < 3; ++c) out[c] = metric == 0 ? std::sqrt(d[c]) : d[c];
}

}  // namespace

bool run_noise_op(OpCode code, const ShadingRegister *const *s, int, const std::array<float, kMaxOpParams> &params,
                  ShadingRegister *out) {
  if (code < OpCode::perlin2d || code > OpCode::worley3d) return false;
  const F3 p{s[0]->v[0], s[0]->v[1], s[0]->v[2]};
  const int width = std::max(1, std::min(4, int(params[0])));
  float r[4] = {0, 0, 0, 0};
  switch (code) {
    case OpCode::perlin2d:
    case OpCode::perlin3d: perlin_n(p, code == OpCode::perlin3d, width, r); break;
    case OpCode::fractal2d:
    case OpCode::fractal3d:
      fractal_n(p, code == OpCode::fractal3d, width, int(s[1]->v[0]), s[2]->v[0], s[3]->v[0], r);
      break;
    case OpCode::cellnoise2d:
    case OpCode::cellnoise3d:
      if (width == 1) {
        r[0] = cell1(p, code == OpCode::cellnoise3d);
      } else {
        const F3 c = cell3(p, code == OpCode::cellnoise3d);
        r[0] = c.x, r[1] = c.y, r[2] = c.z;
      }
      break;
    case OpCode::worley2d:
    case OpCode::worley3d:
      worley_n(p, code == OpCode::worley3d, width, s[1]->v[0], int(s[2]->v[0]), int(params[1]), r);
      break;
    default: break;
  }
  for (int c = 0; c < 4; ++c) out->v[c] = r[c], out->dx[c] = out->dy[c] = 0;
  return true;
}

}  // namespace tessera
