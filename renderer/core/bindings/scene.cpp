// The Scene: meshes, instances, materials, lights, volumes and the camera, as the
// delegate adds and changes them between commits.
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <memory>
#include <optional>
#include <stdexcept>
#include <tuple>

#include "bindings/bindings.h"
#include "volumes/volume.h"

namespace tessera::bindings {

using namespace nb::literals;

namespace {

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

nb::class_<Scene> bind_scene(nb::module_ &m) {
  nb::class_<Scene> scene(m, "Scene");
  scene.def(nb::init<>())
      .def(
          "add_mesh",
          [](Scene &s, Points points, Triangles triangles, Indices material_ids, std::optional<Corners3> normals,
             std::optional<Corners2> uvs, std::optional<Corners3> colors, std::optional<nb::dict> primvars,
             std::optional<CornersN> tangents) {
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
            if (primvars) {
              for (auto [key, value] : *primvars) {
                const std::string name = nb::cast<std::string>(key);
                auto a = nb::cast<CornersN>(value);
                if (a.shape(0) != t || a.shape(2) < 1 || a.shape(2) > 4)
                  throw std::invalid_argument("primvar '" + name + "' must be float32 (T,3,k), k in 1..4");
                MeshPrimvar p;
                p.name = intern_primvar_name(name);
                p.components = int(a.shape(2));
                p.values.assign(a.data(), a.data() + a.size());
                mesh.primvars.push_back(std::move(p));
              }
            }
            if (tangents) {
              if (tangents->shape(0) != t || tangents->shape(2) != 4)
                throw std::invalid_argument("tangents must be float32 (T,3,4)");
              mesh.tangents.assign(tangents->data(), tangents->data() + tangents->size());
            }
            return s.add_mesh(std::move(mesh));
          },
          "points"_a, "triangles"_a, "material_ids"_a, "normals"_a = nb::none(), "uvs"_a = nb::none(),
          "colors"_a = nb::none(), "primvars"_a = nb::none(), "tangents"_a = nb::none())
      .def(
          "set_mesh_points",
          [](Scene &s, uint32_t id, Points points, std::optional<Corners3> normals) {
            std::vector<Vec3> n;
            if (normals) n = to_vec3(normals->data(), normals->shape(0) * 3);
            s.set_mesh_points(id, to_vec3(points.data(), points.shape(0)), std::move(n));
          },
          "mesh"_a, "points"_a, "normals"_a = nb::none())
      .def(
          "add_material",
          [](Scene &s, const PreviewSurface &m, const ShadingProgram *program) { return s.add_material(m, program); },
          "surface"_a, "program"_a = nb::none())
      .def(
          "set_material",
          [](Scene &s, uint32_t id, const PreviewSurface &m, const ShadingProgram *program) {
            s.set_material(id, m, program);
          },
          "material"_a, "surface"_a, "program"_a = nb::none())
      .def(
          "add_material",
          [](Scene &s, const OpenPbrSurface &m, const ShadingProgram *program) { return s.add_material(m, program); },
          "surface"_a, "program"_a = nb::none())
      .def(
          "set_material",
          [](Scene &s, uint32_t id, const OpenPbrSurface &m, const ShadingProgram *program) {
            s.set_material(id, m, program);
          },
          "material"_a, "surface"_a, "program"_a = nb::none())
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
                   });
  return scene;
}

}  // namespace tessera::bindings
