// render(): a window of the image, as AOV arrays; and the AOVs it can fill.
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "bindings/bindings.h"
#include "film/film.h"
#include "integrator/render.h"

namespace tessera::bindings {

using namespace nb::literals;

void bind_render(nb::module_ &m) {
  m.attr("wide_lanes") = kWideLanes;

  nb::class_<RenderResult>(m, "RenderResult")
      .def_ro("width", &RenderResult::width)
      .def_ro("height", &RenderResult::height)
      .def_ro("nan_count", &RenderResult::nan_count)
      .def_ro("samples", &RenderResult::samples)
      .def_ro("seconds", &RenderResult::seconds)
      .def_prop_ro("aovs", [](RenderResult &r) {
        nb::dict d;
        for (auto &[name, data] : r.aovs) {
          const size_t c = size_t(r.channels[name]);
          std::vector<float> copy = data;
          d[name.c_str()] = to_numpy(std::move(copy), {size_t(r.height), size_t(r.width), c});
        }
        return d;
      });

  m.def(
      "render",
      [](const Scene &scene, const RenderSettings &settings, std::tuple<int, int, int, int> window,
         std::vector<std::string> aovs, std::optional<nb::callable> progress) {
        Window w{std::get<0>(window), std::get<1>(window), std::get<2>(window), std::get<3>(window)};
        ProgressFn fn;
        if (progress) {
          nb::callable cb = *progress;
          fn = [cb](uint64_t done, uint64_t total) {
            nb::gil_scoped_acquire gil;
            nb::object r = cb(done, total);
            return r.is_none() || nb::cast<bool>(r);
          };
        }
        nb::gil_scoped_release release;
        return render(scene, settings, w, aovs, fn);
      },
      "scene"_a, "settings"_a, "window"_a, "aovs"_a, "progress"_a = nb::none());

  m.def("aov_names", [] {
    std::vector<std::pair<std::string, int>> v;
    for (const AovInfo &a : aov_table()) v.emplace_back(a.name, a.channels);
    return v;
  });
}

}  // namespace tessera::bindings
