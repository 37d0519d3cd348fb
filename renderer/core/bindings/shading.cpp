// Shading programs (the delegate's compiled UsdShade networks) and the texture cache.
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <array>
#include <string>

#include "bindings/bindings.h"
#include "shading/program.h"
#include "shading/ops.h"
#include "shading/textures.h"

namespace tessera::bindings {

using namespace nb::literals;

void bind_shading(nb::module_ &m) {
  using Value = ShadingProgram::Value;
  nb::class_<ShadingProgram>(m, "ShadingProgram")
      .def(nb::init<>())
      .def("add_texture", &ShadingProgram::add_texture, "path"_a, "wrap_s"_a = "black", "wrap_t"_a = "black",
           "A texture file (may contain <UDIM>); wrap: black, clamp, repeat, mirror or metadata. Returns its index.")
      .def("constant", &ShadingProgram::constant, "dst"_a, "value"_a)
      .def("primvar", &ShadingProgram::primvar, "dst"_a, "name"_a, "fallback"_a)
      .def("transform2d", &ShadingProgram::transform2d, "dst"_a, "src"_a, "rotation_degrees"_a, "scale"_a,
           "translation"_a)
      .def("texture", &ShadingProgram::texture, "dst"_a, "st_src"_a, "texture"_a, "scale"_a = Value{1, 1, 1, 1},
           "bias"_a = Value{0, 0, 0, 0}, "fallback"_a = Value{0, 0, 0, 1})
      .def("op", &ShadingProgram::op, "name"_a, "dst"_a, "srcs"_a, "params"_a = std::vector<float>{},
           "A generic instruction (shading/ops.h): dst = name(srcs registers; params constants).")
      .def("bind", &ShadingProgram::bind, "input"_a, "src"_a, "component"_a = 0)
      .def_prop_ro("instruction_count", &ShadingProgram::instruction_count);

  // Test entry point: the program on one triangle (0,0,0), (1,0,0), (0,1,0) with uvs
  // equal to xy, at barycentrics `at` (N,2) whose footprint derivatives are `derivs`
  // (db1/dx, db2/dx, db1/dy, db2/dy); primvars {name: float32 (3, k)} per corner.
  m.def(
      "shading_program_eval",
      [](const ShadingProgram &program, const std::vector<int> &registers, Samples2 at,
         std::array<float, 4> derivs, std::optional<nb::dict> primvars, std::optional<Matrix> xform,
         std::array<float, 3> view) {
        ShadingProgram p = program;
        p.compile();
        Mesh mesh;
        mesh.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
        mesh.triangles = {0, 1, 2};
        mesh.material_ids = {0};
        mesh.uvs = {{0, 0}, {1, 0}, {0, 1}};
        if (primvars) {
          for (auto [key, value] : *primvars) {
            auto a = nb::cast<nb::ndarray<const float, nb::shape<3, -1>, nb::c_contig, nb::device::cpu>>(value);
            MeshPrimvar pv;
            pv.name = intern_primvar_name(nb::cast<std::string>(key));
            pv.components = int(a.shape(1));
            pv.values.assign(a.data(), a.data() + a.size());
            mesh.primvars.push_back(std::move(pv));
          }
        }
        Transform xf;
        if (xform) xf = Transform::from_usd(xform->data());
        const size_t n = at.shape(0), r = registers.size();
        std::vector<float> out(n * r * 12);
        for (size_t i = 0; i < n; ++i) {
          ShadingContext ctx;
          ctx.mesh = &mesh;
          ctx.b1 = at.data()[2 * i], ctx.b2 = at.data()[2 * i + 1];
          ctx.db1dx = derivs[0], ctx.db2dx = derivs[1], ctx.db1dy = derivs[2], ctx.db2dy = derivs[3];
          ctx.xf = xform ? &xf : nullptr;
          ctx.view = Vec3(view[0], view[1], view[2]);
          const std::vector<ShadingRegister> regs = p.evaluate(ctx, registers);
          for (size_t k = 0; k < r; ++k)
            for (int c = 0; c < 4; ++c) {
              float *o = &out[(i * r + k) * 12];
              o[c] = regs[k].v[c], o[4 + c] = regs[k].dx[c], o[8 + c] = regs[k].dy[c];
            }
        }
        return to_numpy(std::move(out), {n, r, 3, 4});
      },
      "program"_a, "registers"_a, "at"_a, "derivs"_a = std::array<float, 4>{0, 0, 0, 0}, "primvars"_a = nb::none(),
      "xform"_a = nb::none(), "view"_a = std::array<float, 3>{0, 0, 0},
      "Test entry point: registers (N, R, 3, 4) (value, d/dx, d/dy) of the program on a unit triangle.");

  m.def("configure_textures", &configure_textures, "max_memory_mb"_a, "filtering"_a = true,
        "The texture cache's memory limit (MB), process-wide (tessera:textureCacheMemory); "
        "filtering=False: point lookups at the finest level (for comparisons).");
  m.def("texture_stats", [] {
    const TextureStats s = texture_stats();
    nb::dict d;
    d["files_opened"] = s.files_opened;
    d["cache_memory_bytes"] = s.cache_memory_bytes;
    d["cache_memory_limit_mb"] = s.cache_memory_limit_mb;
    d["peak_tiles"] = s.peak_tiles;
    d["bytes_read"] = s.bytes_read;
    d["tile_lookups"] = s.tile_lookups;
    d["tile_misses"] = s.tile_misses;
    d["hit_rate"] = s.tile_lookups > 0 ? 1.0 - double(s.tile_misses) / double(s.tile_lookups) : 1.0;
    d["lookups"] = s.lookups;
    d["resident_textures"] = s.resident_textures;
    d["resident_bytes"] = s.resident_bytes;
    return d;
  });
}

}  // namespace tessera::bindings
