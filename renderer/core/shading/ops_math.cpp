// Per-component math of shading programs, with the chain rule on the footprint
// derivatives (a texture looked up after st has been scaled, offset or warped by these ops
// filters over the right area). Semantics are MaterialX's standard library (stdlib's
// genglsl implementations): modulo is x - y floor(x / y), mix is bg (1 - t) + fg t,
// smoothstep is 0 below low and 1 at or above high.
#include <cmath>
#include <algorithm>

#include "shading/ops.h"
#include "shading/program.h"

namespace tessera {

namespace {

// One component's value and derivatives (forward-mode dual number).
struct Dual {
  float v = 0, dx = 0, dy = 0;
};

Dual at(const ShadingRegister &r, int c) { return {r.v[c], r.dx[c], r.dy[c]}; }
void put(ShadingRegister *r, int c, Dual d) { r->v[c] = d.v, r->dx[c] = d.dx, r->dy[c] = d.dy; }

Dual operator+(Dual a, Dual b) { return {a.v + b.v, a.dx + b.dx, a.dy + b.dy}; }
Dual operator-(Dual a, Dual b) { return {a.v - b.v, a.dx - b.dx, a.dy - b.dy}; }
Dual operator*(Dual a, Dual b) { return {a.v * b.v, a.dx * b.v + a.v * b.dx, a.dy * b.v + a.v * b.dy}; }
Dual operator/(Dual a, Dual b) {
  const float v = a.v / b.v;
  return {v, (a.dx - v * b.dx) / b.v, (a.dy - v * b.dy) / b.v};
}
// f(a) with f'(a) = slope.
Dual chain(Dual a, float v, float slope) { return {v, a.dx * slope, a.dy * slope}; }
Dual constant(float v) { return {v, 0, 0}; }

Dual unary(OpCode code, Dual a) {
  const float x = a.v;
  switch (code) {
    case OpCode::absval: return chain(a, std::fabs(x), x < 0 ? -1.f : 1.f);
    case OpCode::floor: return constant(std::floor(x));
    case OpCode::ceil: return constant(std::ceil(x));
    case OpCode::round: return constant(std::round(x));
    case OpCode::fract: return chain(a, x - std::floor(x), 1);
    case OpCode::sign: return constant(float((x > 0) - (x < 0)));
    case OpCode::sqrt: {
      const float s = std::sqrt(x);
      return chain(a, s, s > 0 ? 0.5f / s : 0.f);
    }
    case OpCode::exp: {
      const float e = std::exp(x);
      return chain(a, e, e);
    }
    case OpCode::ln: return chain(a, std::log(x), 1 / x);
    case OpCode::sin: return chain(a, std::sin(x), std::cos(x));
    case OpCode::cos: return chain(a, std::cos(x), -std::sin(x));
    case OpCode::tan: {
      const float c = std::cos(x);
      return chain(a, std::tan(x), 1 / (c * c));
    }
    case OpCode::asin: return chain(a, std::asin(x), 1 / std::sqrt(std::max(1 - x * x, 1e-12f)));
    case OpCode::acos: return chain(a, std::acos(x), -1 / std::sqrt(std::max(1 - x * x, 1e-12f)));
    case OpCode::atan: return chain(a, std::atan(x), 1 / (1 + x * x));
    default: return a;
  }
}

Dual binary(OpCode code, Dual a, Dual b) {
  switch (code) {
    case OpCode::add: return a + b;
    case OpCode::subtract: return a - b;
    case OpCode::multiply: return a * b;
    case OpCode::divide: return a / b;
    case OpCode::modulo: {
      const float q = std::floor(a.v / b.v);
      return {a.v - b.v * q, a.dx - b.dx * q, a.dy - b.dy * q};
    }
    case OpCode::power: {
      const float v = std::pow(a.v, b.v);
      const float da = b.v * std::pow(a.v, b.v - 1);
      const float db = a.v > 0 ? v * std::log(a.v) : 0.f;
      return {v, da * a.dx + db * b.dx, da * a.dy + db * b.dy};
    }
    case OpCode::min: return a.v <= b.v ? a : b;
    case OpCode::max: return a.v >= b.v ? a : b;
    case OpCode::atan2: {
      // MaterialX atan2(iny, inx): inputs (iny, inx) in that order.
      const float r2 = a.v * a.v + b.v * b.v;
      const float sa = r2 > 0 ? b.v / r2 : 0.f, sb = r2 > 0 ? -a.v / r2 : 0.f;
      return {std::atan2(a.v, b.v), sa * a.dx + sb * b.dx, sa * a.dy + sb * b.dy};
    }
    default: return a;
  }
}

Dual smoothstep(Dual x, Dual low, Dual high) {
  if (x.v >= high.v) return constant(1);
  if (x.v <= low.v) return constant(0);
  const Dual t = (x - low) / (high - low);
  return t * t * (constant(3) - constant(2) * t);
}

}  // namespace

bool run_math_op(OpCode code, const ShadingRegister *const *s, int nsrc, const std::array<float, kMaxOpParams> &params,
                 ShadingRegister *out) {
  if (code <= OpCode::atan) {
    for (int c = 0; c < 4; ++c) put(out, c, unary(code, at(*s[0], c)));
    return true;
  }
  if (code <= OpCode::atan2) {
    for (int c = 0; c < 4; ++c) put(out, c, binary(code, at(*s[0], c), at(*s[1], c)));
    return true;
  }
  const int n = std::max(1, std::min(4, int(params[0])));
  switch (code) {
    case OpCode::clamp:
      for (int c = 0; c < 4; ++c) {
        const Dual x = at(*s[0], c), lo = at(*s[1], c), hi = at(*s[2], c);
        put(out, c, x.v < lo.v ? lo : (x.v > hi.v ? hi : x));
      }
      return true;
    case OpCode::mix:
      for (int c = 0; c < 4; ++c) {
        const Dual fg = at(*s[0], c), bg = at(*s[1], c), t = at(*s[2], c);
        put(out, c, bg * (constant(1) - t) + fg * t);
      }
      return true;
    case OpCode::smoothstep:
      for (int c = 0; c < 4; ++c) put(out, c, smoothstep(at(*s[0], c), at(*s[1], c), at(*s[2], c)));
      return true;
    case OpCode::remap:
      for (int c = 0; c < 4; ++c) {
        const Dual x = at(*s[0], c), il = at(*s[1], c), ih = at(*s[2], c), ol = at(*s[3], c), oh = at(*s[4], c);
        put(out, c, ol + (x - il) * (oh - ol) / (ih - il));
      }
      return true;
    case OpCode::ifgreater:
    case OpCode::ifgreatereq:
    case OpCode::ifequal:
      for (int c = 0; c < 4; ++c) {
        const float a = s[0]->v[c], b = s[1]->v[c];
        const bool yes = code == OpCode::ifgreater ? a > b : (code == OpCode::ifgreatereq ? a >= b : a == b);
        put(out, c, at(*s[yes ? 2 : 3], c));
      }
      return true;
    case OpCode::dot:
    case OpCode::magnitude:
    case OpCode::normalize: {
      const ShadingRegister &b = code == OpCode::dot ? *s[1] : *s[0];
      Dual d;
      for (int c = 0; c < n; ++c) d = d + at(*s[0], c) * at(b, c);
      if (code == OpCode::dot) {
        for (int c = 0; c < 4; ++c) put(out, c, d);
        return true;
      }
      const float m = std::sqrt(d.v);
      const Dual mag = chain(d, m, m > 0 ? 0.5f / m : 0.f);
      if (code == OpCode::magnitude) {
        for (int c = 0; c < 4; ++c) put(out, c, mag);
        return true;
      }
      for (int c = 0; c < 4; ++c)
        put(out, c, c < n && m > 0 ? at(*s[0], c) / mag : at(*s[0], c));
      return true;
    }
    case OpCode::cross: {
      const ShadingRegister &a = *s[0], &b = *s[1];
      for (int c = 0; c < 3; ++c) {
        const int i = (c + 1) % 3, j = (c + 2) % 3;
        put(out, c, at(a, i) * at(b, j) - at(a, j) * at(b, i));
      }
      put(out, 3, constant(0));
      return true;
    }
    case OpCode::gather:
      for (int k = 0; k < 4; ++k) {
        const int c = int(params[k]);
        put(out, k, c >= 0 && c < 4 ? at(*s[std::min(k, nsrc - 1)], c) : constant(0));
      }
      return true;
    default: return false;
  }
}

namespace {

constexpr OpInfo kOps[] = {
    {"absval", OpCode::absval, 1, 1},      {"floor", OpCode::floor, 1, 1},
    {"ceil", OpCode::ceil, 1, 1},          {"round", OpCode::round, 1, 1},
    {"fract", OpCode::fract, 1, 1},        {"sign", OpCode::sign, 1, 1},
    {"sqrt", OpCode::sqrt, 1, 1},          {"exp", OpCode::exp, 1, 1},
    {"ln", OpCode::ln, 1, 1},              {"sin", OpCode::sin, 1, 1},
    {"cos", OpCode::cos, 1, 1},            {"tan", OpCode::tan, 1, 1},
    {"asin", OpCode::asin, 1, 1},          {"acos", OpCode::acos, 1, 1},
    {"atan", OpCode::atan, 1, 1},          {"add", OpCode::add, 2, 2},
    {"subtract", OpCode::subtract, 2, 2},  {"multiply", OpCode::multiply, 2, 2},
    {"divide", OpCode::divide, 2, 2},      {"modulo", OpCode::modulo, 2, 2},
    {"power", OpCode::power, 2, 2},        {"min", OpCode::min, 2, 2},
    {"max", OpCode::max, 2, 2},            {"atan2", OpCode::atan2, 2, 2},
    {"clamp", OpCode::clamp, 3, 3},        {"mix", OpCode::mix, 3, 3},
    {"smoothstep", OpCode::smoothstep, 3, 3}, {"remap", OpCode::remap, 5, 5},
    {"ifgreater", OpCode::ifgreater, 4, 4}, {"ifgreatereq", OpCode::ifgreatereq, 4, 4},
    {"ifequal", OpCode::ifequal, 4, 4},    {"dot", OpCode::dot, 2, 2},
    {"magnitude", OpCode::magnitude, 1, 1}, {"normalize", OpCode::normalize, 1, 1},
    {"cross", OpCode::cross, 2, 2},        {"gather", OpCode::gather, 1, 4},
    {"position", OpCode::position, 0, 0},  {"normal", OpCode::normal, 0, 0},
    {"tangent", OpCode::tangent, 0, 0},    {"bitangent", OpCode::bitangent, 0, 0},
    {"viewdirection", OpCode::viewdirection, 0, 0},
    {"perlin2d", OpCode::perlin2d, 1, 1},  {"perlin3d", OpCode::perlin3d, 1, 1},
    {"fractal2d", OpCode::fractal2d, 4, 4}, {"fractal3d", OpCode::fractal3d, 4, 4},
    {"cellnoise2d", OpCode::cellnoise2d, 1, 1}, {"cellnoise3d", OpCode::cellnoise3d, 1, 1},
    {"worley2d", OpCode::worley2d, 3, 3},  {"worley3d", OpCode::worley3d, 3, 3},
    {"hsvtorgb", OpCode::hsvtorgb, 1, 1},  {"rgbtohsv", OpCode::rgbtohsv, 1, 1},
};
static_assert(sizeof(kOps) / sizeof(kOps[0]) == size_t(OpCode::count), "every opcode has a name");

}  // namespace

const OpInfo *find_op(const std::string &name) {
  for (const OpInfo &o : kOps)
    if (name == o.name) return &o;
  return nullptr;
}

const OpInfo &op_info(OpCode code) {
  for (const OpInfo &o : kOps)
    if (o.code == code) return o;
  return kOps[0];
}

void run_op(OpCode code, const ShadingRegister *const *srcs, int nsrc, const std::array<float, kMaxOpParams> &params,
            const ShadingContext &ctx, ShadingRegister *out) {
  if (run_math_op(code, srcs, nsrc, params, out)) return;
  if (run_geometry_op(code, params, ctx, out)) return;
  if (run_color_op(code, srcs, out)) return;
  run_noise_op(code, srcs, nsrc, params, out);
}

}  // namespace tessera
