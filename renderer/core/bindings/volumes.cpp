// VDB grids: read (OpenVDB, held as NanoVDB) and, for the tests, written.
#include <nanobind/stl/array.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include "bindings/bindings.h"
#include "volumes/grid.h"

namespace tessera::bindings {

using namespace nb::literals;

void bind_volumes(nb::module_ &m) {
  nb::class_<VolumeGrid>(m, "VolumeGrid")
      .def_prop_ro("value_type",
                   [](const VolumeGrid &g) { return g.value_type() == VolumeGrid::ValueType::vec3 ? "vec3" : "float"; })
      .def_prop_ro("name", &VolumeGrid::name)
      .def_prop_ro("file", &VolumeGrid::file)
      .def_prop_ro("active_voxels", &VolumeGrid::active_voxels)
      .def_prop_ro("nan_voxels", &VolumeGrid::nan_voxels)
      .def_prop_ro("memory_bytes", &VolumeGrid::memory_bytes)
      .def_prop_ro("max_value", &VolumeGrid::max_value)
      .def_prop_ro("world_bounds", [](const VolumeGrid &g) {
        Vec3 lo, hi;
        g.local_bounds(&lo, &hi);
        return std::make_tuple(std::array<float, 3>{lo.x, lo.y, lo.z}, std::array<float, 3>{hi.x, hi.y, hi.z});
      });

  m.def("load_vdb_grid", &load_vdb_grid, "path"_a, "name"_a, "index"_a = -1,
        nb::call_guard<nb::gil_scoped_release>(),
        "Loads (or returns the cached) grid `name` of an OpenVDB file, held as NanoVDB.");
  m.def(
      "write_vdb",
      [](const std::string &path, nb::list grids) {
        std::vector<DenseGrid> dense;
        for (nb::handle item : grids) {
          auto t = nb::cast<nb::tuple>(item);
          if (t.size() != 4) throw std::invalid_argument("each grid is (name, array, voxel_size, origin)");
          auto arr = nb::cast<nb::ndarray<const float, nb::c_contig, nb::device::cpu>>(t[1]);
          DenseGrid d;
          d.name = nb::cast<std::string>(t[0]);
          if (arr.ndim() != 3 && !(arr.ndim() == 4 && arr.shape(3) == 3))
            throw std::invalid_argument("a dense grid is (X, Y, Z) or (X, Y, Z, 3) float32");
          for (int a = 0; a < 3; ++a) d.dims[a] = int(arr.shape(a));
          d.channels = arr.ndim() == 4 ? 3 : 1;
          d.values.assign(arr.data(), arr.data() + arr.size());
          d.voxel_size = nb::cast<float>(t[2]);
          auto o = nb::cast<std::array<float, 3>>(t[3]);
          d.origin = Vec3(o[0], o[1], o[2]);
          dense.push_back(std::move(d));
        }
        nb::gil_scoped_release release;
        write_vdb(path, dense);
      },
      "path"_a, "grids"_a, "Writes [(name, dense float32 array, voxel_size, origin)] as a VDB file.");
}

}  // namespace tessera::bindings
