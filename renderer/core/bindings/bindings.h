// What the binding files share: the array types at the boundary, numpy results, and the
// function of each file that module.cpp's NB_MODULE calls. The module's documentation is
// ../README.md (tests/core/test_core_readme.py checks that it names every symbol).
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <initializer_list>
#include <utility>
#include <vector>

#include "geometry/scene.h"
#include "math/vec.h"

namespace tessera::bindings {

namespace nb = nanobind;

using Points = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Corners3 = nb::ndarray<const float, nb::shape<-1, 3, 3>, nb::c_contig, nb::device::cpu>;
using CornersN = nb::ndarray<const float, nb::shape<-1, 3, -1>, nb::c_contig, nb::device::cpu>;
using Corners2 = nb::ndarray<const float, nb::shape<-1, 3, 2>, nb::c_contig, nb::device::cpu>;
using Triangles = nb::ndarray<const uint32_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Indices = nb::ndarray<const uint32_t, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using Matrix = nb::ndarray<const double, nb::shape<4, 4>, nb::c_contig, nb::device::cpu>;
using Samples2 = nb::ndarray<const float, nb::shape<-1, 2>, nb::c_contig, nb::device::cpu>;
using Samples3 = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Floats = nb::ndarray<const float, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

// A numpy array that owns `values`.
template <class T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T> &&values, std::initializer_list<size_t> shape) {
  auto *heap = new std::vector<T>(std::move(values));
  nb::capsule owner(heap, [](void *p) noexcept { delete static_cast<std::vector<T> *>(p); });
  return nb::ndarray<nb::numpy, T>(heap->data(), shape, owner);
}

inline std::vector<Vec3> to_vec3(const float *data, size_t count) {
  std::vector<Vec3> v(count);
  for (size_t i = 0; i < count; ++i) v[i] = Vec3(data[3 * i], data[3 * i + 1], data[3 * i + 2]);
  return v;
}

// structs.cpp: the boundary structs (PreviewSurface, Light, Camera, RenderSettings,
// VolumeShader), settable field by field and by keyword.
void bind_structs(nb::module_ &m);
// volumes.cpp: VDB grids, loaded and written.
void bind_volumes(nb::module_ &m);
// shading.cpp: shading programs and the texture cache.
void bind_shading(nb::module_ &m);
// scene.cpp: the Scene the delegate fills.
nb::class_<Scene> bind_scene(nb::module_ &m);
// render.cpp: render() and its result.
void bind_render(nb::module_ &m);
// test_entry_points.cpp: the kernel's pieces one at a time, for the statistical tests.
void bind_test_entry_points(nb::module_ &m, nb::class_<Scene> &scene);

}  // namespace tessera::bindings
