#include "shading/program.h"

#include <cmath>
#include <mutex>
#include <stdexcept>
#include <unordered_map>

#include "geometry/scene.h"
#include "shading/openpbr_inputs.h"

namespace tessera {

namespace {

struct InputInfo {
  const char *name;
  ShadingInput input;
  int components;
};
// UsdPreviewSurface's input names; colours and the normal take 3 components.
constexpr InputInfo kInputs[] = {
    {"diffuseColor", ShadingInput::diffuse_color, 3},
    {"emissiveColor", ShadingInput::emissive_color, 3},
    {"specularColor", ShadingInput::specular_color, 3},
    {"normal", ShadingInput::normal, 3},
    {"metallic", ShadingInput::metallic, 1},
    {"roughness", ShadingInput::roughness, 1},
    {"clearcoat", ShadingInput::clearcoat, 1},
    {"clearcoatRoughness", ShadingInput::clearcoat_roughness, 1},
    {"opacity", ShadingInput::opacity, 1},
    {"opacityThreshold", ShadingInput::opacity_threshold, 1},
    {"ior", ShadingInput::ior, 1},
};

int input_components(ShadingInput input) {
  for (const InputInfo &i : kInputs)
    if (i.input == input) return i.components;
  return 1;
}

}  // namespace

uint32_t intern_primvar_name(const std::string &name) {
  static std::mutex mutex;
  static std::unordered_map<std::string, uint32_t> ids;
  std::lock_guard<std::mutex> lock(mutex);
  auto it = ids.emplace(name, uint32_t(ids.size())).first;
  return it->second;
}

int ShadingProgram::add_texture(const std::string &path, const std::string &wrap_s, const std::string &wrap_t) {
  parse_texture_wrap(wrap_s);  // an unknown mode is an error at once: it names no instruction
  parse_texture_wrap(wrap_t);
  texture_specs_.push_back({path, wrap_s, wrap_t});
  compiled_ = false;
  return int(texture_specs_.size() - 1);
}

void ShadingProgram::constant(int dst, Value value) {
  Instruction i{Op::constant};
  i.dst = dst;
  i.a = value;
  code_.push_back(i);
  primvar_names_.emplace_back();
}

void ShadingProgram::primvar(int dst, const std::string &name, Value fallback) {
  Instruction i{Op::primvar};
  i.dst = dst;
  i.index = int(intern_primvar_name(name));
  i.a = fallback;
  code_.push_back(i);
  primvar_names_.push_back(name);
}

void ShadingProgram::transform2d(int dst, int src, float rotation_degrees, std::array<float, 2> scale,
                                 std::array<float, 2> translation) {
  Instruction i{Op::transform2d};
  i.dst = dst;
  i.src = src;
  const double r = double(rotation_degrees) * M_PI / 180.0;
  // a: the 2x2 matrix R(rotation) * diag(scale), row major; b: the translation.
  const float c = float(std::cos(r)), s = float(std::sin(r));
  i.a = {c * scale[0], -s * scale[1], s * scale[0], c * scale[1]};
  i.b = {translation[0], translation[1], 0, 0};
  i.c = {rotation_degrees, scale[0], scale[1], 0};
  code_.push_back(i);
  primvar_names_.emplace_back();
}

void ShadingProgram::texture(int dst, int st_src, int texture, Value scale, Value bias, Value fallback) {
  Instruction i{Op::texture};
  i.dst = dst;
  i.src = st_src;
  i.index = texture;
  i.a = scale;
  i.b = bias;
  i.c = fallback;
  code_.push_back(i);
  primvar_names_.emplace_back();
}

void ShadingProgram::op(const std::string &name, int dst, const std::vector<int> &srcs,
                        const std::vector<float> &params) {
  const OpInfo *info = find_op(name);
  if (!info) throw std::invalid_argument("shading program: unknown op '" + name + "'");
  if (int(srcs.size()) < info->min_sources || int(srcs.size()) > info->max_sources)
    throw std::invalid_argument("shading program: op '" + name + "' takes " + std::to_string(info->min_sources) +
                                ".." + std::to_string(info->max_sources) + " sources, not " +
                                std::to_string(srcs.size()));
  if (params.size() > size_t(kMaxOpParams))
    throw std::invalid_argument("shading program: op '" + name + "' takes at most 4 params");
  Instruction i{Op::generic};
  i.dst = dst;
  i.code = info->code;
  i.nsrc = int(srcs.size());
  for (size_t k = 0; k < srcs.size(); ++k) i.srcs[k] = srcs[k];
  for (size_t k = 0; k < params.size(); ++k) i.params[k] = params[k];
  i.src = srcs.empty() ? -1 : srcs[0];
  code_.push_back(i);
  primvar_names_.emplace_back();
}

void ShadingProgram::bind(const std::string &input, int src, int component) {
  bindings_.push_back(Binding{-1, input, src, component});
  compiled_ = false;
}

std::string ShadingProgram::describe(size_t k) const {
  static const char *names[] = {"constant", "primvar", "transform2d", "texture", "op"};
  std::string s = "instruction " + std::to_string(k) + " (" + names[int(code_[k].op)];
  if (code_[k].op == Op::generic) s += std::string(" ") + op_info(code_[k].code).name;
  if (code_[k].op == Op::primvar) s += " '" + primvar_names_[k] + "'";
  return s + ")";
}

std::vector<uint32_t> ShadingProgram::slice_for(const std::vector<int> &registers) const {
  // Backwards from the end: an instruction is needed when it writes a register needed
  // after it; then what it reads is needed before it.
  bool needed[kRegisters] = {};
  for (int r : registers) needed[r] = true;
  std::vector<uint32_t> slice;
  for (size_t k = code_.size(); k-- > 0;) {
    const Instruction &i = code_[k];
    if (!needed[i.dst]) continue;
    needed[i.dst] = false;
    for (int s = 0; s < i.source_count(); ++s) needed[i.source(s)] = true;
    slice.push_back(uint32_t(k));
  }
  return {slice.rbegin(), slice.rend()};
}

void ShadingProgram::compile(MaterialKind kind) {
  kind_ = kind;
  const bool openpbr = kind == MaterialKind::openpbr;
  auto fail = [](const std::string &what) { throw std::invalid_argument("shading program: " + what); };
  bool written[kRegisters] = {};
  for (size_t k = 0; k < code_.size(); ++k) {
    const Instruction &i = code_[k];
    if (i.dst < 0 || i.dst >= kRegisters)
      fail(describe(k) + " writes register " + std::to_string(i.dst) + ", outside 0..63");
    for (int s = 0; s < i.source_count(); ++s) {
      const int r = i.source(s);
      if (r < 0 || r >= kRegisters) fail(describe(k) + " reads register " + std::to_string(r) + ", outside 0..63");
      if (!written[r]) fail(describe(k) + " reads register " + std::to_string(r) + " before it is written");
    }
    if (i.op == Op::texture && (i.index < 0 || size_t(i.index) >= texture_specs_.size()))
      fail(describe(k) + " names texture " + std::to_string(i.index) + ", but the program has " +
           std::to_string(texture_specs_.size()));
    written[i.dst] = true;
  }
  bound_.assign(openpbr ? size_t(openpbr_input_count()) : size_t(ShadingInput::count), -1);
  std::vector<int> all_registers, cutout_registers;
  for (size_t k = 0; k < bindings_.size(); ++k) {
    Binding &b = bindings_[k];
    const std::string what = "binding " + std::to_string(k) + " ('" + b.name + "')";
    b.input = -1;
    if (openpbr) {
      b.input = openpbr_input_index(b.name);
    } else {
      for (const InputInfo &i : kInputs)
        if (b.name == i.name) b.input = int(i.input);
    }
    if (b.input < 0) {
      std::string names;
      if (openpbr) {
        for (int i = 0; i < openpbr_input_count(); ++i)
          names += std::string(names.empty() ? "" : ", ") + openpbr_input_name(i);
      } else {
        for (const InputInfo &i : kInputs) names += std::string(names.empty() ? "" : ", ") + i.name;
      }
      fail(what + " names no " + (openpbr ? "OpenPBR parameter" : "UsdPreviewSurface input") + " (expected one of " +
           names + ")");
    }
    const int n = openpbr ? openpbr_input_components(b.input) : input_components(ShadingInput(b.input));
    if (b.src < 0 || b.src >= kRegisters) fail(what + " reads register " + std::to_string(b.src) + ", outside 0..63");
    if (b.component < 0 || b.component + n > 4)
      fail(what + " reads components " + std::to_string(b.component) + ".." + std::to_string(b.component + n - 1) +
           " of a 4-component register");
    if (!written[b.src]) fail(what + " reads register " + std::to_string(b.src) + ", which no instruction writes");
    bound_[size_t(b.input)] = int16_t(k);  // a later binding of the same input wins
    all_registers.push_back(b.src);
    if (!openpbr && (ShadingInput(b.input) == ShadingInput::opacity ||
                     ShadingInput(b.input) == ShadingInput::opacity_threshold))
      cutout_registers.push_back(b.src);
  }
  all_ = slice_for(all_registers);
  cutout_ = slice_for(cutout_registers);
  textures_.clear();
  for (const TextureSpec &t : texture_specs_)
    textures_.push_back(
        std::make_shared<TextureRef>(t.path, parse_texture_wrap(t.wrap_s), parse_texture_wrap(t.wrap_t)));
  compiled_ = true;
}

bool ShadingProgram::binds_emission() const {
  if (kind_ == MaterialKind::preview_surface) return binds(ShadingInput::emissive_color);
  for (size_t k = 0; k < bound_.size(); ++k)
    if (bound_[k] >= 0 && openpbr_input_is_emission(int(k))) return true;
  return false;
}

bool ShadingProgram::binds_openpbr_constants() const {
  if (kind_ != MaterialKind::openpbr) return false;
  for (size_t k = 0; k < bound_.size(); ++k)
    if (bound_[k] >= 0 && openpbr_input_feeds_constants(int(k))) return true;
  return false;
}

bool ShadingProgram::has_cutout(const PreviewSurface &surface) const {
  return binds(ShadingInput::opacity) && (binds(ShadingInput::opacity_threshold) || surface.opacity_threshold > 0);
}

void ShadingProgram::run(const std::vector<uint32_t> &slice, const ShadingContext &ctx, Register *regs) const {
  for (uint32_t k : slice) {
    const Instruction &i = code_[k];
    Register &out = regs[i.dst];
    switch (i.op) {
      case Op::constant:
        for (int c = 0; c < 4; ++c) out.v[c] = i.a[c], out.dx[c] = out.dy[c] = 0;
        break;
      case Op::primvar: {
        const MeshPrimvar *pv = nullptr;
        if (ctx.mesh)
          for (const MeshPrimvar &p : ctx.mesh->primvars)
            if (p.name == uint32_t(i.index)) pv = &p;
        const int k_have = pv ? pv->components : 0;
        for (int c = 0; c < 4; ++c) {
          if (c < k_have) {
            const float *q = &pv->values[size_t(ctx.triangle) * 3 * size_t(k_have)];
            const float q0 = q[c], q1 = q[k_have + c], q2 = q[2 * k_have + c];
            out.v[c] = q0 * (1 - ctx.b1 - ctx.b2) + q1 * ctx.b1 + q2 * ctx.b2;
            out.dx[c] = (q1 - q0) * ctx.db1dx + (q2 - q0) * ctx.db2dx;
            out.dy[c] = (q1 - q0) * ctx.db1dy + (q2 - q0) * ctx.db2dy;
          } else {
            out.v[c] = i.a[c], out.dx[c] = out.dy[c] = 0;
          }
        }
        break;
      }
      case Op::transform2d: {
        // UsdTransform2d: translation + R(rotation) * (scale * in.xy); zw pass through.
        const Register in = regs[i.src];
        out = in;
        out.v[0] = i.b[0] + i.a[0] * in.v[0] + i.a[1] * in.v[1];
        out.v[1] = i.b[1] + i.a[2] * in.v[0] + i.a[3] * in.v[1];
        out.dx[0] = i.a[0] * in.dx[0] + i.a[1] * in.dx[1];
        out.dx[1] = i.a[2] * in.dx[0] + i.a[3] * in.dx[1];
        out.dy[0] = i.a[0] * in.dy[0] + i.a[1] * in.dy[1];
        out.dy[1] = i.a[2] * in.dy[0] + i.a[3] * in.dy[1];
        break;
      }
      case Op::texture: {
        const Register &st = regs[i.src];
        float rgba[4];
        if (textures_[size_t(i.index)]->lookup(st.v[0], st.v[1], st.dx[0], st.dx[1], st.dy[0], st.dy[1], rgba,
                                               ctx.anisotropic)) {
          for (int c = 0; c < 4; ++c) out.v[c] = rgba[c] * i.a[c] + i.b[c];
        } else {
          for (int c = 0; c < 4; ++c) out.v[c] = i.c[c];
        }
        for (int c = 0; c < 4; ++c) out.dx[c] = out.dy[c] = 0;
        break;
      }
      case Op::generic: {
        // Sources are copied first: an op may write a register it reads.
        Register in[kMaxOpSources];
        const Register *srcs[kMaxOpSources];
        for (int s = 0; s < i.nsrc; ++s) in[s] = regs[i.srcs[size_t(s)]], srcs[s] = &in[s];
        run_op(i.code, srcs, i.nsrc, i.params, ctx, &out);
        break;
      }
    }
  }
}

namespace {
Vec3 vec3_of(const float *v) { return {v[0], v[1], v[2]}; }
}  // namespace

void ShadingProgram::shade(const ShadingContext &ctx, PreviewSurface *m) const {
  if (kind_ != MaterialKind::preview_surface || (all_.empty() && bindings_.empty())) return;
  Register regs[kRegisters];
  run(all_, ctx, regs);
  for (size_t k = 0; k < size_t(ShadingInput::count); ++k) {
    if (bound_[k] < 0) continue;
    const Binding &b = bindings_[size_t(bound_[k])];
    const float *v = &regs[b.src].v[b.component];
    switch (ShadingInput(b.input)) {
      case ShadingInput::diffuse_color: m->diffuse_color = vec3_of(v); break;
      case ShadingInput::emissive_color: m->emissive_color = vec3_of(v); break;
      case ShadingInput::specular_color: m->specular_color = vec3_of(v); break;
      case ShadingInput::normal: m->normal = vec3_of(v); break;
      case ShadingInput::metallic: m->metallic = v[0]; break;
      case ShadingInput::roughness: m->roughness = v[0]; break;
      case ShadingInput::clearcoat: m->clearcoat = v[0]; break;
      case ShadingInput::clearcoat_roughness: m->clearcoat_roughness = v[0]; break;
      case ShadingInput::opacity: m->opacity = v[0]; break;
      case ShadingInput::opacity_threshold: m->opacity_threshold = v[0]; break;
      case ShadingInput::ior: m->ior = v[0]; break;
      case ShadingInput::count: break;
    }
  }
}

std::vector<ShadingRegister> ShadingProgram::evaluate(const ShadingContext &ctx,
                                                     const std::vector<int> &registers) const {
  for (int r : registers)
    if (r < 0 || r >= kRegisters) throw std::invalid_argument("register " + std::to_string(r) + " outside 0..63");
  Register regs[kRegisters] = {};
  run(slice_for(registers), ctx, regs);
  std::vector<ShadingRegister> out;
  for (int r : registers) out.push_back(regs[r]);
  return out;
}

void ShadingProgram::shade(const ShadingContext &ctx, OpenPbrSurface *m) const {
  if (kind_ != MaterialKind::openpbr || (all_.empty() && bindings_.empty())) return;
  Register regs[kRegisters];
  run(all_, ctx, regs);
  for (size_t k = 0; k < bound_.size(); ++k) {
    if (bound_[k] < 0) continue;
    const Binding &b = bindings_[size_t(bound_[k])];
    set_openpbr_input(m, int(k), &regs[b.src].v[b.component]);
  }
}

bool ShadingProgram::cutout_hides(const ShadingContext &ctx, const PreviewSurface &surface) const {
  if (kind_ != MaterialKind::preview_surface) return false;
  Register regs[kRegisters];
  run(cutout_, ctx, regs);
  auto value = [&](ShadingInput input, float constant) {
    const int k = bound_[size_t(input)];
    if (k < 0) return constant;
    const Binding &b = bindings_[size_t(k)];
    return regs[b.src].v[b.component];
  };
  const float threshold = value(ShadingInput::opacity_threshold, surface.opacity_threshold);
  return threshold > 0 && value(ShadingInput::opacity, surface.opacity) < threshold;
}

}  // namespace tessera
