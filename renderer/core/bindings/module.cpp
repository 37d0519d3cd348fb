// renderer._core: the boundary between the Python scene layer and the C++ kernel.
// Flat numpy arrays and small structs in, numpy arrays out (see ../README.md).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/function.h>
#include <nanobind/stl/map.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <functional>
#include <map>
#include <optional>
#include <string>

#include "film/film.h"
#include "geometry/scene.h"
#include "integrator/render.h"
#include "lights/light.h"
#include "materials/preview_surface.h"
#include "math/polynomial_trig.h"
#include "sampling/sobol.h"
#include "volumes/grid.h"
#include "volumes/volume.h"

namespace nb = nanobind;
using namespace nb::literals;

namespace tessera {
namespace {

using Points = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Corners3 = nb::ndarray<const float, nb::shape<-1, 3, 3>, nb::c_contig, nb::device::cpu>;
using Corners2 = nb::ndarray<const float, nb::shape<-1, 3, 2>, nb::c_contig, nb::device::cpu>;
using Triangles = nb::ndarray<const uint32_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Indices = nb::ndarray<const uint32_t, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using Matrix = nb::ndarray<const double, nb::shape<4, 4>, nb::c_contig, nb::device::cpu>;
using Samples2 = nb::ndarray<const float, nb::shape<-1, 2>, nb::c_contig, nb::device::cpu>;
using Samples3 = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Floats = nb::ndarray<const float, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

template <class T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T> &&values, std::initializer_list<size_t> shape) {
  auto *heap = new std::vector<T>(std::move(values));
  nb::capsule owner(heap, [](void *p) noexcept { delete static_cast<std::vector<T> *>(p); });
  return nb::ndarray<nb::numpy, T>(heap->data(), shape, owner);
}

std::vector<Vec3> to_vec3(const float *data, size_t count) {
  std::vector<Vec3> v(count);
  for (size_t i = 0; i < count; ++i) v[i] = Vec3(data[3 * i], data[3 * i + 1], data[3 * i + 2]);
  return v;
}

// Keyword construction for the boundary structs: every field settable by name.
template <class T>
class Fields {
 public:
  explicit Fields(nb::class_<T> &cls) : cls_(cls) {}
  template <class V>
  Fields &scalar(const char *name, V T::*member) {
    cls_.def_rw(name, member);
    setters_[name] = [member](T &t, nb::handle h) { t.*member = nb::cast<V>(h); };
    return *this;
  }
  Fields &vec3(const char *name, Vec3 T::*member) {
    cls_.def_prop_rw(
        name, [member](const T &t) { Vec3 v = t.*member; return std::array<float, 3>{v.x, v.y, v.z}; },
        [member](T &t, std::array<float, 3> v) { t.*member = Vec3(v[0], v[1], v[2]); });
    setters_[name] = [member](T &t, nb::handle h) {
      auto v = nb::cast<std::array<float, 3>>(h);
      t.*member = Vec3(v[0], v[1], v[2]);
    };
    return *this;
  }
  Fields &matrix(const char *name, double (T::*member)[16]) {
    auto set = [member](T &t, nb::handle h) {
      auto m = nb::cast<Matrix>(h);
      for (int i = 0; i < 16; ++i) (t.*member)[i] = m.data()[i];
    };
    cls_.def_prop_rw(
        name,
        [member](const T &t) {
          std::vector<double> v((t.*member), (t.*member) + 16);
          return to_numpy(std::move(v), {4, 4});
        },
        [set](T &t, nb::handle h) { set(t, h); });
    setters_[name] = set;
    return *this;
  }
  void finish() {
    auto setters = setters_;
    cls_.def("__init__", [setters](T *self, nb::kwargs kwargs) {
      new (self) T();
      for (auto [key, value] : kwargs) {
        std::string k = nb::cast<std::string>(key);
        auto it = setters.find(k);
        if (it == setters.end()) throw nb::type_error(("unknown field '" + k + "'").c_str());
        it->second(*self, value);
      }
    });
  }

 private:
  nb::class_<T> &cls_;
  std::map<std::string, std::function<void(T &, nb::handle)>> setters_;
};

// Evaluates BSDF queries in a local frame (normal +z): for the statistical tests.
PreviewSurfaceBsdf local_bsdf(const PreviewSurface &m, const float *wo) {
  Frame f = Frame::from_normal(Vec3(0, 0, 1));
  return PreviewSurfaceBsdf(m, m.diffuse_color, f, Vec3(0, 0, 1), Vec3(wo[0], wo[1], wo[2]));
}


// The volume the bindings' add_volume / set_volume describe.
VolumeInstance make_volume(const VolumeShader &shader, std::shared_ptr<VolumeGrid> density,
                           std::shared_ptr<VolumeGrid> temperature, std::shared_ptr<VolumeGrid> emission,
                           std::shared_ptr<VolumeGrid> color,
                           std::optional<std::tuple<std::array<float, 3>, std::array<float, 3>>> bounds,
                           int32_t prim_id) {
  VolumeInstance v;
  v.shader = shader;
  v.density = std::move(density);
  v.temperature = std::move(temperature);
  v.emission = std::move(emission);
  v.color = std::move(color);
  v.prim_id = prim_id;
  if (bounds) {
    auto [lo, hi] = *bounds;
    v.has_box = true;
    v.box_lo = Vec3(lo[0], lo[1], lo[2]);
    v.box_hi = Vec3(hi[0], hi[1], hi[2]);
  }
  return v;
}
}  // namespace
}  // namespace tessera

using namespace tessera;

NB_MODULE(TESSERA_MODULE_NAME, m) {
  m.doc() = "Tessera's C++ path-tracing core (Embree, TBB).";
  nb::exception<Cancelled>(m, "Cancelled");
  nb::register_exception_translator([](const std::exception_ptr &p, void *) {
    try {
      std::rethrow_exception(p);
    } catch (const VdbFileNotFound &e) {
      PyErr_SetString(PyExc_FileNotFoundError, e.what());
    } catch (const GridNotFound &e) {
      PyErr_SetString(PyExc_KeyError, e.what());
    }
  });

  nb::enum_<LightKind>(m, "LightKind")
      .value("distant", LightKind::distant)
      .value("sphere", LightKind::sphere)
      .value("rect", LightKind::rect)
      .value("disk", LightKind::disk)
      .value("cylinder", LightKind::cylinder)
      .value("dome", LightKind::dome);

  nb::class_<PreviewSurface> ps(m, "PreviewSurface");
  Fields<PreviewSurface>(ps)
      .vec3("diffuse_color", &PreviewSurface::diffuse_color)
      .vec3("emissive_color", &PreviewSurface::emissive_color)
      .scalar("use_specular_workflow", &PreviewSurface::use_specular_workflow)
      .vec3("specular_color", &PreviewSurface::specular_color)
      .scalar("metallic", &PreviewSurface::metallic)
      .scalar("roughness", &PreviewSurface::roughness)
      .scalar("clearcoat", &PreviewSurface::clearcoat)
      .scalar("clearcoat_roughness", &PreviewSurface::clearcoat_roughness)
      .scalar("opacity", &PreviewSurface::opacity)
      .scalar("opacity_threshold", &PreviewSurface::opacity_threshold)
      .scalar("ior", &PreviewSurface::ior)
      .vec3("normal", &PreviewSurface::normal)
      .scalar("use_vertex_color", &PreviewSurface::use_vertex_color)
      .finish();

  nb::class_<Light> light(m, "Light");
  Fields<Light>(light)
      .scalar("kind", &Light::kind)
      .matrix("xform", &Light::xform)
      .vec3("radiance", &Light::radiance)
      .scalar("normalize", &Light::normalize)
      .scalar("radius", &Light::radius)
      .scalar("width", &Light::width)
      .scalar("height", &Light::height)
      .scalar("length", &Light::length)
      .scalar("angle", &Light::angle)
      .scalar("treat_as_point", &Light::treat_as_point)
      .scalar("diffuse", &Light::diffuse)
      .scalar("specular", &Light::specular)
      .scalar("camera_visible", &Light::camera_visible)
      .scalar("prim_id", &Light::prim_id)
      .finish();

  nb::class_<Camera> cam(m, "Camera");
  Fields<Camera>(cam)
      .matrix("xform", &Camera::xform)
      .scalar("orthographic", &Camera::orthographic)
      .scalar("focal_length", &Camera::focal_length)
      .scalar("horizontal_aperture", &Camera::horizontal_aperture)
      .scalar("vertical_aperture", &Camera::vertical_aperture)
      .scalar("horizontal_aperture_offset", &Camera::horizontal_aperture_offset)
      .scalar("vertical_aperture_offset", &Camera::vertical_aperture_offset)
      .scalar("near", &Camera::near)
      .scalar("far", &Camera::far)
      .scalar("f_stop", &Camera::f_stop)
      .scalar("focus_distance", &Camera::focus_distance)
      .finish();

  nb::class_<RenderSettings> rs(m, "RenderSettings");
  Fields<RenderSettings>(rs)
      .scalar("width", &RenderSettings::width)
      .scalar("height", &RenderSettings::height)
      .scalar("samples", &RenderSettings::samples)
      .scalar("max_depth", &RenderSettings::max_depth)
      .scalar("roulette_depth", &RenderSettings::roulette_depth)
      .scalar("clamp_indirect", &RenderSettings::clamp_indirect)
      .scalar("seed", &RenderSettings::seed)
      .scalar("frame", &RenderSettings::frame)
      .scalar("filter", &RenderSettings::filter)
      .scalar("filter_width", &RenderSettings::filter_width)
      .scalar("threads", &RenderSettings::threads)
      .scalar("path_stream", &RenderSettings::path_stream)
      .finish();
  m.attr("wide_lanes") = kWideLanes;

  nb::class_<VolumeShader> vs(m, "VolumeShader");
  Fields<VolumeShader>(vs)
      .scalar("density", &VolumeShader::density)
      .vec3("scattering", &VolumeShader::scattering)
      .vec3("absorption", &VolumeShader::absorption)
      .vec3("emission", &VolumeShader::emission)
      .scalar("blackbody", &VolumeShader::blackbody)
      .scalar("temperature_scale", &VolumeShader::temperature_scale)
      .scalar("anisotropy", &VolumeShader::anisotropy)
      .finish();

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

  nb::class_<Scene>(m, "Scene")
      .def(nb::init<>())
      .def(
          "add_mesh",
          [](Scene &s, Points points, Triangles triangles, Indices material_ids, std::optional<Corners3> normals,
             std::optional<Corners2> uvs, std::optional<Corners3> colors) {
            Mesh mesh;
            mesh.points = to_vec3(points.data(), points.shape(0));
            mesh.triangles.assign(triangles.data(), triangles.data() + triangles.size());
            mesh.material_ids.assign(material_ids.data(), material_ids.data() + material_ids.size());
            const size_t t = material_ids.shape(0);
            if (triangles.shape(0) != t) throw std::invalid_argument("triangles and material_ids disagree");
            if (normals) {
              if (normals->shape(0) != t) throw std::invalid_argument("normals must be (T,3,3)");
              mesh.normals = to_vec3(normals->data(), 3 * t);
            }
            if (uvs) {
              if (uvs->shape(0) != t) throw std::invalid_argument("uvs must be (T,3,2)");
              mesh.uvs.resize(3 * t);
              for (size_t i = 0; i < 3 * t; ++i) mesh.uvs[i] = {uvs->data()[2 * i], uvs->data()[2 * i + 1]};
            }
            if (colors) {
              if (colors->shape(0) != t) throw std::invalid_argument("colors must be (T,3,3)");
              mesh.colors = to_vec3(colors->data(), 3 * t);
            }
            return s.add_mesh(std::move(mesh));
          },
          "points"_a, "triangles"_a, "material_ids"_a, "normals"_a = nb::none(), "uvs"_a = nb::none(),
          "colors"_a = nb::none())
      .def(
          "set_mesh_points",
          [](Scene &s, uint32_t id, Points points, std::optional<Corners3> normals) {
            std::vector<Vec3> n;
            if (normals) n = to_vec3(normals->data(), normals->shape(0) * 3);
            s.set_mesh_points(id, to_vec3(points.data(), points.shape(0)), std::move(n));
          },
          "mesh"_a, "points"_a, "normals"_a = nb::none())
      .def("add_material", &Scene::add_material)
      .def("set_material", &Scene::set_material)
      .def(
          "add_instance",
          [](Scene &s, uint32_t mesh, Matrix xform, int32_t prim_id, int32_t instance_id, bool double_sided,
             bool left_handed) {
            return s.add_instance(mesh, xform.data(), prim_id, instance_id, double_sided, left_handed);
          },
          "mesh"_a, "xform"_a, "prim_id"_a = -1, "instance_id"_a = -1, "double_sided"_a = true,
          "left_handed"_a = false)
      .def(
          "add_instances",
          [](Scene &s, uint32_t mesh, nb::ndarray<const double, nb::shape<-1, 4, 4>, nb::c_contig, nb::device::cpu> xforms,
             int32_t prim_id, nb::ndarray<const int32_t, nb::shape<-1>, nb::c_contig, nb::device::cpu> instance_ids,
             bool double_sided, bool left_handed) {
            const size_t n = xforms.shape(0);
            if (instance_ids.shape(0) != n) throw std::invalid_argument("xforms and instance_ids disagree");
            std::vector<uint32_t> ids(n);
            for (size_t i = 0; i < n; ++i)
              ids[i] = s.add_instance(mesh, xforms.data() + 16 * i, prim_id, instance_ids.data()[i], double_sided,
                                      left_handed);
            return to_numpy(std::move(ids), {n});
          },
          "mesh"_a, "xforms"_a, "prim_id"_a, "instance_ids"_a, "double_sided"_a = true, "left_handed"_a = false,
          "Many instances of one mesh (a point instancer's prototype): returns their ids.")
      .def(
          "set_instance_transforms",
          [](Scene &s, nb::ndarray<const uint32_t, nb::shape<-1>, nb::c_contig, nb::device::cpu> ids,
             nb::ndarray<const double, nb::shape<-1, 4, 4>, nb::c_contig, nb::device::cpu> xforms) {
            if (ids.shape(0) != xforms.shape(0)) throw std::invalid_argument("ids and xforms disagree");
            for (size_t i = 0; i < ids.shape(0); ++i) s.set_instance_transform(ids.data()[i], xforms.data() + 16 * i);
          },
          "ids"_a, "xforms"_a)
      .def(
          "set_instance_transform",
          [](Scene &s, uint32_t id, Matrix xform) { s.set_instance_transform(id, xform.data()); }, "instance"_a,
          "xform"_a)
      .def(
          "add_volume",
          [](Scene &s, const VolumeShader &shader, Matrix xform, std::shared_ptr<VolumeGrid> density,
             std::shared_ptr<VolumeGrid> temperature, std::shared_ptr<VolumeGrid> emission,
             std::shared_ptr<VolumeGrid> color,
             std::optional<std::tuple<std::array<float, 3>, std::array<float, 3>>> bounds, int32_t prim_id) {
            return s.add_volume(make_volume(shader, density, temperature, emission, color, bounds, prim_id),
                                xform.data());
          },
          "shader"_a, "xform"_a, "density"_a = nb::none(), "temperature"_a = nb::none(), "emission"_a = nb::none(),
          "color"_a = nb::none(), "bounds"_a = nb::none(), "prim_id"_a = -1)
      .def(
          "set_volume",
          [](Scene &s, uint32_t id, const VolumeShader &shader, Matrix xform, std::shared_ptr<VolumeGrid> density,
             std::shared_ptr<VolumeGrid> temperature, std::shared_ptr<VolumeGrid> emission,
             std::shared_ptr<VolumeGrid> color,
             std::optional<std::tuple<std::array<float, 3>, std::array<float, 3>>> bounds, int32_t prim_id) {
            s.set_volume(id, make_volume(shader, density, temperature, emission, color, bounds, prim_id),
                         xform.data());
          },
          "volume"_a, "shader"_a, "xform"_a, "density"_a = nb::none(), "temperature"_a = nb::none(),
          "emission"_a = nb::none(), "color"_a = nb::none(), "bounds"_a = nb::none(), "prim_id"_a = -1,
          "Replaces a volume's shader and grids; with neither density nor bounds it holds no medium.")
      .def(
          "set_volume_transform",
          [](Scene &s, uint32_t id, Matrix xform) { s.set_volume_transform(id, xform.data()); }, "volume"_a,
          "xform"_a)
      .def(
          "set_blackbody_table",
          [](Scene &s, Points table, float max_kelvin) {
            s.set_blackbody_table(to_vec3(table.data(), table.shape(0)), max_kelvin);
          },
          "table"_a, "max_kelvin"_a)
      .def_prop_ro("volume_count", [](const Scene &s) { return s.volumes().size(); })
      .def("add_light", &Scene::add_light)
      .def("set_light", &Scene::set_light)
      .def("set_camera", &Scene::set_camera)
      .def("commit", &Scene::commit, nb::call_guard<nb::gil_scoped_release>())
      .def_prop_ro("triangle_count", &Scene::triangle_count)
      .def_prop_ro("light_count", [](const Scene &s) { return s.lights().size(); })
      .def_prop_ro("bounds",
                   [](const Scene &s) {
                     Vec3 lo = s.bounds_min(), hi = s.bounds_max();
                     return std::make_tuple(std::array<float, 3>{lo.x, lo.y, lo.z},
                                            std::array<float, 3>{hi.x, hi.y, hi.z});
                   })
      .def(
          "intersect",
          [](const Scene &s, Points origins, Points directions) {
            const size_t n = origins.shape(0);
            if (directions.shape(0) != n) throw std::invalid_argument("origins and directions disagree");
            std::vector<float> t(n);
            std::vector<int32_t> inst(n), tri(n);
            {
              nb::gil_scoped_release release;
              for (size_t i = 0; i < n; ++i) {
                Ray r;
                r.o = Vec3(origins.data()[3 * i], origins.data()[3 * i + 1], origins.data()[3 * i + 2]);
                r.d = normalize(Vec3(directions.data()[3 * i], directions.data()[3 * i + 1],
                                     directions.data()[3 * i + 2]));
                Hit h = s.intersect(r, false);
                bool surface = h.kind == Hit::surface;
                t[i] = surface ? h.t : kInf;
                inst[i] = surface ? int32_t(h.instance) : -1;
                tri[i] = surface ? int32_t(h.triangle) : -1;
              }
            }
            return std::make_tuple(to_numpy(std::move(t), {n}), to_numpy(std::move(inst), {n}),
                                   to_numpy(std::move(tri), {n}));
          },
          "origins"_a, "directions"_a,
          "Closest surface hit per ray: (t, instance, triangle); inf/-1 where nothing is hit.");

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

  m.def(
      "sampler_points",
      [](uint32_t px, uint32_t py, uint32_t count, float frame, uint32_t seed, uint32_t dimensions,
         bool cached) {
        std::vector<float> out(size_t(count) * dimensions * 2);
        DimensionSeeds seeds(Sampler::pixel_seed(px, py, frame, seed));
        for (uint32_t i = 0; i < count; ++i) {
          const Sampler s = cached ? Sampler(seeds, i) : Sampler(seeds.pixel_seed(), i);
          for (uint32_t d = 0; d < dimensions; ++d) {
            Vec2 u = s.sample_2d(d);
            out[(size_t(i) * dimensions + d) * 2] = u.x;
            out[(size_t(i) * dimensions + d) * 2 + 1] = u.y;
          }
        }
        return to_numpy(std::move(out), {count, dimensions, 2});
      },
      "pixel_x"_a, "pixel_y"_a, "count"_a, "frame"_a = 1.0f, "seed"_a = 0, "dimensions"_a = 4, "cached"_a = false,
      "The renderer's 2D sample points for one pixel: (count, dimensions, 2); `cached` draws them "
      "through the per-pixel seed cache the renderer uses.");

  // Statistical-test entry points: BSDF queries in a local frame with normal +z.
  m.def(
      "bsdf_eval",
      [](const PreviewSurface &mat, Samples3 wo, Samples3 wi) {
        const size_t n = wo.shape(0);
        std::vector<float> out(3 * n);
        for (size_t i = 0; i < n; ++i) {
          PreviewSurfaceBsdf b = local_bsdf(mat, wo.data() + 3 * i);
          Vec3 f = b.eval(Vec3(wi.data()[3 * i], wi.data()[3 * i + 1], wi.data()[3 * i + 2])).total();
          out[3 * i] = f.x, out[3 * i + 1] = f.y, out[3 * i + 2] = f.z;
        }
        return to_numpy(std::move(out), {n, 3});
      },
      "material"_a, "wo"_a, "wi"_a, "f(wo, wi) |cos theta_i| per pair.");
  m.def(
      "bsdf_pdf",
      [](const PreviewSurface &mat, Samples3 wo, Samples3 wi) {
        const size_t n = wo.shape(0);
        std::vector<float> out(n);
        for (size_t i = 0; i < n; ++i) {
          PreviewSurfaceBsdf b = local_bsdf(mat, wo.data() + 3 * i);
          out[i] = b.pdf(Vec3(wi.data()[3 * i], wi.data()[3 * i + 1], wi.data()[3 * i + 2]));
        }
        return to_numpy(std::move(out), {n});
      },
      "material"_a, "wo"_a, "wi"_a);
  m.def(
      "bsdf_sample",
      [](const PreviewSurface &mat, Samples3 wo, Samples3 u) {
        const size_t n = wo.shape(0);
        std::vector<float> wi(3 * n, 0), weight(3 * n, 0), pdf(n, 0);
        std::vector<uint8_t> delta(n, 0), ok(n, 0);
        for (size_t i = 0; i < n; ++i) {
          PreviewSurfaceBsdf b = local_bsdf(mat, wo.data() + 3 * i);
          BsdfSample s;
          if (!b.sample(u.data()[3 * i], {u.data()[3 * i + 1], u.data()[3 * i + 2]}, &s)) continue;
          Vec3 w = s.weight();
          wi[3 * i] = s.wi.x, wi[3 * i + 1] = s.wi.y, wi[3 * i + 2] = s.wi.z;
          weight[3 * i] = w.x, weight[3 * i + 1] = w.y, weight[3 * i + 2] = w.z;
          pdf[i] = s.pdf;
          delta[i] = s.delta;
          ok[i] = 1;
        }
        return std::make_tuple(to_numpy(std::move(wi), {n, 3}), to_numpy(std::move(weight), {n, 3}),
                               to_numpy(std::move(pdf), {n}), to_numpy(std::move(delta), {n}),
                               to_numpy(std::move(ok), {n}));
      },
      "material"_a, "wo"_a, "u"_a, "(wi, f|cos|/pdf, pdf, delta, ok) per row of u = (u_lobe, u1, u2).");

  // Light queries, for sampling tests.
  m.def(
      "light_sample",
      [](const Light &authored, Samples3 p, Samples2 u) {
        LightInstance l;
        const size_t n = p.shape(0);
        std::vector<float> wi(3 * n, 0), Li(3 * n, 0), pdf(n, 0), dist(n, 0);
        if (prepare_light(authored, &l)) {
          for (size_t i = 0; i < n; ++i) {
            LightSample s;
            Vec3 pi(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
            if (!sample_light(l, pi, {u.data()[2 * i], u.data()[2 * i + 1]}, &s)) continue;
            wi[3 * i] = s.wi.x, wi[3 * i + 1] = s.wi.y, wi[3 * i + 2] = s.wi.z;
            Li[3 * i] = s.Li.x, Li[3 * i + 1] = s.Li.y, Li[3 * i + 2] = s.Li.z;
            pdf[i] = s.pdf;
            dist[i] = s.dist;
          }
        }
        return std::make_tuple(to_numpy(std::move(wi), {n, 3}), to_numpy(std::move(Li), {n, 3}),
                               to_numpy(std::move(pdf), {n}), to_numpy(std::move(dist), {n}));
      },
      "light"_a, "p"_a, "u"_a);
  m.def(
      "light_pdf",
      [](const Light &authored, Samples3 p, Samples3 wi) {
        LightInstance l;
        const size_t n = p.shape(0);
        std::vector<float> pdf(n, 0);
        if (prepare_light(authored, &l)) {
          for (size_t i = 0; i < n; ++i) {
            Vec3 pi(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
            Vec3 w(wi.data()[3 * i], wi.data()[3 * i + 1], wi.data()[3 * i + 2]);
            float t = kInf;
            if (!is_infinite(l) && !intersect_light(l, pi, w, 0, kInf, &t)) continue;
            pdf[i] = light_pdf(l, pi, w, t);
          }
        }
        return to_numpy(std::move(pdf), {n});
      },
      "light"_a, "p"_a, "wi"_a, "Solid-angle pdf of sampling wi from p (0 where wi misses the light).");
  m.def(
      "emissive_triangle_sample",
      [](Samples3 corners, bool two_sided, Samples3 p, Samples2 u) {
        if (corners.shape(0) != 3) throw std::invalid_argument("corners must be 3 points");
        const std::vector<Vec3> c = to_vec3(corners.data(), 3);
        LightInstance l{};
        if (!TriangleLight::prepare(c[0], c[1], c[2], false, two_sided, Vec3(1), &l))
          throw std::invalid_argument("a degenerate triangle");
        const size_t count = p.shape(0);
        std::vector<float> wi(3 * count, 0), pdf(count, 0), dist(count, 0);
        for (size_t i = 0; i < count; ++i) {
          LightSample s;
          const Vec3 pi(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
          if (!sample_light(l, pi, {u.data()[2 * i], u.data()[2 * i + 1]}, &s)) continue;
          wi[3 * i] = s.wi.x, wi[3 * i + 1] = s.wi.y, wi[3 * i + 2] = s.wi.z;
          pdf[i] = s.pdf;
          dist[i] = s.dist;
        }
        return std::make_tuple(to_numpy(std::move(wi), {count, 3}), to_numpy(std::move(pdf), {count}),
                               to_numpy(std::move(dist), {count}));
      },
      "corners"_a, "two_sided"_a, "p"_a, "u"_a,
      "(wi, pdf, dist) of an emissive triangle's light samples from each p (pdf 0: none).");
  m.def(
      "polynomial_trig",
      [](Floats x) {
        const size_t n = x.shape(0);
        std::vector<float> s(n), c(n), a(n);
        for (size_t i = 0; i < n; ++i) {
          sincos_nonnegative<ScalarMath>(x.data()[i], &s[i], &c[i]);
          a[i] = asin_unit<ScalarMath>(std::min(1.0f, std::fabs(x.data()[i])));
        }
        return std::make_tuple(to_numpy(std::move(s), {n}), to_numpy(std::move(c), {n}), to_numpy(std::move(a), {n}));
      },
      "x"_a, "(sin x, cos x, asin min(1, |x|)) by math/polynomial_trig.h, for x >= 0.");
}
