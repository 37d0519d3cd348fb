// The generic instructions of a shading program (`ShadingProgram::op`): per-component
// math over 4-float registers with their footprint derivatives (ops_math.cpp), the
// geometric inputs of the shading point (ops_geometry.cpp), MaterialX's noises
// (ops_noise.cpp) and its HSV conversions (ops_color.cpp). Each is named by a string
// when the program is built and runs by an opcode; the delegate composes MaterialX's
// nodes from them (renderer/delegate/shading/mtlx_nodes.py).
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace tessera {

struct ShadingContext;

// A register: value and its derivatives along the footprint's two axes, per component.
struct ShadingRegister {
  float v[4], dx[4], dy[4];
};

enum class OpCode : uint8_t {
  // unary, per component: f(a)
  absval, floor, ceil, round, fract, sign, sqrt, exp, ln, sin, cos, tan, asin, acos, atan,
  // binary, per component: f(a, b)
  add, subtract, multiply, divide, modulo, power, min, max, atan2,
  // per component, MaterialX's input order
  clamp,       // (in, low, high)
  mix,         // (fg, bg, mix): bg (1 - mix) + fg mix
  smoothstep,  // (in, low, high)
  remap,       // (in, inlow, inhigh, outlow, outhigh)
  ifgreater,   // (value1, value2, in1, in2): value1 > value2 ? in1 : in2
  ifgreatereq, // >=
  ifequal,     // ==
  // over the first n = params[0] components; the result in every component (normalize: n)
  dot, magnitude, normalize,
  cross,       // 3 components
  // lane k = srcs[min(k, n - 1)] component params[k] (swizzle, extract, combine, convert)
  gather,
  // the shading point; params[0] 0 object space, 1 world space (viewdirection: the
  // arriving ray's direction, from the viewer to the point)
  position, normal, tangent, bitangent, viewdirection,
  // MaterialX noises (mx_noise.glsl); params[0] the output width 1..4
  perlin2d, perlin3d,      // (p)
  fractal2d, fractal3d,    // (p, octaves, lacunarity, diminish)
  cellnoise2d, cellnoise3d,  // (p); width 1 or 3
  worley2d, worley3d,      // (p, jitter, style); params[1] the metric (0 euclidean)
  // MaterialX's HSV conversions (ops_color.cpp); w passes through
  hsvtorgb, rgbtohsv,
  count
};

constexpr int kMaxOpSources = 6;
constexpr int kMaxOpParams = 4;

struct OpInfo {
  const char *name;
  OpCode code;
  int min_sources, max_sources;
};
// The op named `name`, or nullptr.
const OpInfo *find_op(const std::string &name);
const OpInfo &op_info(OpCode code);

// out = op(srcs) at ctx. `out` may alias none of srcs (the program copies first).
void run_op(OpCode code, const ShadingRegister *const *srcs, int nsrc, const std::array<float, kMaxOpParams> &params,
            const ShadingContext &ctx, ShadingRegister *out);

// Split by file: each returns false when `code` is not its family's.
bool run_math_op(OpCode code, const ShadingRegister *const *srcs, int nsrc,
                 const std::array<float, kMaxOpParams> &params, ShadingRegister *out);
bool run_geometry_op(OpCode code, const std::array<float, kMaxOpParams> &params, const ShadingContext &ctx,
                     ShadingRegister *out);
bool run_color_op(OpCode code, const ShadingRegister *const *srcs, ShadingRegister *out);
bool run_noise_op(OpCode code, const ShadingRegister *const *srcs, int nsrc,
                  const std::array<float, kMaxOpParams> &params, ShadingRegister *out);

}  // namespace tessera
