// Shading programs (the delegate's compiled UsdShade networks) and the texture cache.
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>

#include <array>
#include <string>

#include "bindings/bindings.h"
#include "shading/program.h"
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
      .def("bind", &ShadingProgram::bind, "input"_a, "src"_a, "component"_a = 0)
      .def_prop_ro("instruction_count", &ShadingProgram::instruction_count);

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
    return d;
  });
}

}  // namespace tessera::bindings
