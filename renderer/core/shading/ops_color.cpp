// MaterialX's HSV conversions (libraries/stdlib/genglsl/lib/mx_hsv.glsl, after OSL's
// opcolor.cpp): hue in [0, 1), the fourth component passes through. No derivatives (the
// conversion is piecewise; nothing filters its result).
#include <algorithm>
#include <cmath>

#include "shading/ops.h"

namespace tessera {

namespace {

void hsv_to_rgb(const float *hsv, float *rgb) {
  float h = hsv[0];
  const float s = hsv[1], v = hsv[2];
  if (s < 0.0001f) {
    rgb[0] = rgb[1] = rgb[2] = v;
    return;
  }
  h = 6.0f * (h - std::floor(h));
  const int hi = int(std::trunc(h));
  const float f = h - float(hi), p = v * (1.0f - s), q = v * (1.0f - s * f), t = v * (1.0f - s * (1.0f - f));
  const float table[6][3] = {{v, t, p}, {q, v, p}, {p, v, t}, {p, q, v}, {t, p, v}, {v, p, q}};
  const float *c = table[std::min(std::max(hi, 0), 5)];
  rgb[0] = c[0], rgb[1] = c[1], rgb[2] = c[2];
}

void rgb_to_hsv(const float *c, float *hsv) {
  const float r = c[0], g = c[1], b = c[2];
  const float lo = std::min(r, std::min(g, b)), hi = std::max(r, std::max(g, b)), delta = hi - lo;
  const float s = hi > 0.0f ? delta / hi : 0.0f;
  float h = 0.0f;
  if (s > 0.0f) {
    if (r >= hi)
      h = (g - b) / delta;
    else if (g >= hi)
      h = 2.0f + (b - r) / delta;
    else
      h = 4.0f + (r - g) / delta;
    h *= 1.0f / 6.0f;
    if (h < 0.0f) h += 1.0f;
  }
  hsv[0] = h, hsv[1] = s, hsv[2] = hi;
}

}  // namespace

bool run_color_op(OpCode code, const ShadingRegister *const *s, ShadingRegister *out) {
  if (code != OpCode::hsvtorgb && code != OpCode::rgbtohsv) return false;
  float r[3];
  (code == OpCode::hsvtorgb ? hsv_to_rgb : rgb_to_hsv)(s[0]->v, r);
  for (int c = 0; c < 4; ++c) out->v[c] = c < 3 ? r[c] : s[0]->v[3], out->dx[c] = out->dy[c] = 0;
  return true;
}

}  // namespace tessera
