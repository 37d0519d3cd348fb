// Shading networks as the core runs them: a flat list of instructions over 64 registers
// of 4 floats (UsdPrimvarReader, UsdTransform2d, UsdUVTexture and constants, in the order
// the delegate's compiler emits them), and the UsdPreviewSurface inputs bound to register
// components. Each register also carries its derivatives along the two axes of the ray
// cone's footprint, so a texture lookup knows the area of st it covers. For every bound
// input the program keeps the slice of instructions that input needs: the cut-out filter
// runs only opacity's.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "materials/material_kind.h"
#include "materials/openpbr.h"
#include "materials/preview_surface.h"
#include "math/vec.h"
#include "shading/ops.h"
#include "shading/textures.h"

namespace tessera {

struct Mesh;
struct Transform;
struct Hit;
struct SurfacePoint;
class Scene;

// Primvar names are interned once, when meshes and programs are made: the primvar
// instruction compares ids, never strings.
uint32_t intern_primvar_name(const std::string &name);

// Where a program runs: a triangle of a mesh, the hit's barycentrics, and how they change
// along the footprint's two axes (zero: a point lookup at the finest level).
struct ShadingContext {
  const Mesh *mesh = nullptr;
  uint32_t triangle = 0;
  float b1 = 0, b2 = 0;
  float db1dx = 0, db2dx = 0, db1dy = 0, db2dy = 0;
  bool anisotropic = true;  // TextureRef::lookup's filter (false after rough bounces)
  const Transform *xf = nullptr;  // the instance's object to world; null: the identity
  Vec3 view{0, 0, 0};  // the arriving ray's direction (world, unit); zero where there is none
};

// The UsdPreviewSurface inputs a program may drive.
enum class ShadingInput : uint8_t {
  diffuse_color,
  emissive_color,
  specular_color,
  normal,
  metallic,
  roughness,
  clearcoat,
  clearcoat_roughness,
  opacity,
  opacity_threshold,
  ior,
  count
};

class ShadingProgram {
 public:
  static constexpr int kRegisters = 64;
  using Value = std::array<float, 4>;

  // Building (the bindings' ShadingProgram): nothing is checked until compile().
  int add_texture(const std::string &path, const std::string &wrap_s, const std::string &wrap_t);
  void constant(int dst, Value value);
  void primvar(int dst, const std::string &name, Value fallback);
  void transform2d(int dst, int src, float rotation_degrees, std::array<float, 2> scale,
                   std::array<float, 2> translation);
  void texture(int dst, int st_src, int texture, Value scale, Value bias, Value fallback);
  // A generic instruction (shading/ops.h): `name` one of its ops, sources registers,
  // params its constants; an unknown name or a wrong source count is invalid_argument
  // at once (it names no instruction yet).
  void op(const std::string &name, int dst, const std::vector<int> &srcs, const std::vector<float> &params);
  // `input`: a UsdPreviewSurface input name, or an OpenPBR parameter name for a program
  // on an OpenPBR material; resolved by compile() against the material's kind.
  void bind(const std::string &input, int src, int component);

  // What Scene::add_material does with a copy: checks every instruction and binding
  // (std::invalid_argument naming the first bad one: a register read before it is
  // written, a register or texture index out of range, an unknown input), opens the
  // textures in the TextureSystem and cuts the slices.
  void compile(MaterialKind kind = MaterialKind::preview_surface);
  MaterialKind kind() const { return kind_; }

  // `surface` with every bound input replaced by its value at ctx.
  void shade(const ShadingContext &ctx, PreviewSurface *surface) const;
  // The same for a program compiled for an OpenPBR material.
  void shade(const ShadingContext &ctx, OpenPbrSurface *surface) const;
  // Whether the cut-out hides the surface at ctx: opacity < opacityThreshold, either of
  // them bound or the constant of `surface`. Runs opacity's (and the threshold's) slice.
  bool cutout_hides(const ShadingContext &ctx, const PreviewSurface &surface) const;
  bool binds(ShadingInput input) const {
    return kind_ == MaterialKind::preview_surface && bound_[size_t(input)] >= 0;
  }
  // Whether a bound input feeds the emission (emissiveColor; OpenPBR's emission_*).
  bool binds_emission() const;
  // Whether a bound OpenPBR input feeds the BSDF's per-material constants (OpenPbrConstants;
  // shading/openpbr_inputs.h openpbr_input_feeds_constants).
  bool binds_openpbr_constants() const;
  // opacityThreshold > 0 (constant) or bound, with opacity bound: a per-point cut-out.
  bool has_cutout(const PreviewSurface &surface) const;
  size_t instruction_count() const { return code_.size(); }
  // The registers `registers` at ctx (the test entry point shading_program_eval).
  std::vector<ShadingRegister> evaluate(const ShadingContext &ctx, const std::vector<int> &registers) const;

 private:
  enum class Op : uint8_t { constant, primvar, transform2d, texture, generic };
  struct Instruction {
    Op op;
    int dst = 0, src = -1;  // src: the first source (transform2d, texture, generic)
    int index = 0;       // primvar name id, texture index
    Value a{}, b{}, c{};  // constant / fallback; texture scale, bias, fallback; transform
    OpCode code = OpCode::count;  // generic: the op, its other sources and its params
    int nsrc = 0;
    std::array<int, kMaxOpSources> srcs{};
    std::array<float, kMaxOpParams> params{};
    int source_count() const { return op == Op::generic ? nsrc : (src >= 0 ? 1 : 0); }
    int source(int k) const { return op == Op::generic ? srcs[size_t(k)] : src; }
  };
  struct Binding {
    int input = -1;  // ShadingInput, or the openpbr_input_index; -1 until compile()
    std::string name;
    int src = 0, component = 0;
  };
  struct TextureSpec {
    std::string path, wrap_s, wrap_t;
  };
  using Register = ShadingRegister;

  void run(const std::vector<uint32_t> &slice, const ShadingContext &ctx, Register *regs) const;
  std::vector<uint32_t> slice_for(const std::vector<int> &registers) const;
  std::string describe(size_t instruction) const;

  std::vector<Instruction> code_;
  std::vector<TextureSpec> texture_specs_;
  std::vector<Binding> bindings_;
  std::vector<std::string> primvar_names_;  // of primvar instructions, for messages
  // After compile():
  std::vector<std::shared_ptr<const TextureRef>> textures_;
  // Per input of the kind's table: index into bindings_, or -1.
  std::vector<int16_t> bound_ = std::vector<int16_t>(size_t(ShadingInput::count), -1);
  MaterialKind kind_ = MaterialKind::preview_surface;
  std::vector<uint32_t> all_, cutout_;  // instructions every binding needs; the cut-out's
  bool compiled_ = false;
};

// The shading step after Scene::surface_point: the hit's material with its program's
// bound inputs evaluated there, over the footprint of a ray cone of width `cone_width`
// arriving along `dir`. A material without a program comes back as it is.
// `anisotropic`: camera rays and rays after delta bounces filter anisotropically, the
// others (wide cones after rough bounces) trilinearly.
PreviewSurface shade(const Scene &scene, const Hit &hit, const SurfacePoint &sp, Vec3 dir, float cone_width,
                     bool anisotropic = true);
// The same for an OpenPBR material (Scene::openpbr(sp.material) is not null).
OpenPbrSurface shade_openpbr(const Scene &scene, const Hit &hit, const SurfacePoint &sp, Vec3 dir, float cone_width,
                             bool anisotropic = true);

}  // namespace tessera
