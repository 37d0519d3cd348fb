// The scene's store and commit: what the bindings add and change, and the Embree BVHs
// (one per mesh, instanced in a top-level one) that commit() rebuilds where they changed.
#include "geometry/scene.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <stdexcept>
#include <string>

#include "geometry/scene_embree.h"

namespace tessera {

namespace {

void error_callback(void *, RTCError code, const char *message) {
  // Embree errors are programming errors on our side; surface them loudly.
  throw std::runtime_error(std::string("Embree error ") + std::to_string(int(code)) + ": " +
                           (message ? message : ""));
}

}  // namespace

// opacityThreshold cut-outs: the surface is absent where opacity < threshold. A bound
// opacity is evaluated at the hit (its slice of the program alone), for camera, path and
// shadow rays alike (this filter is both the intersect and the occluded one).
void mesh_cutout_filter(const RTCFilterFunctionNArguments *args) {
  auto *mesh = static_cast<const Mesh *>(args->geometryUserPtr);
  const Scene &scene = *mesh->owner;
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] != -1) continue;
    const unsigned prim = RTCHitN_primID(args->hit, args->N, i);
    const uint32_t material = mesh->material_ids[prim];
    const ShadingProgram *program = scene.program(material);
    if (program && program->has_cutout(scene.material(material))) {
      ShadingContext ctx;
      ctx.mesh = mesh;
      ctx.triangle = prim;
      ctx.b1 = RTCHitN_u(args->hit, args->N, i);
      ctx.b2 = RTCHitN_v(args->hit, args->N, i);
      // Instances are attached to the top scene as geometry i + 1 (commit).
      const unsigned inst = args->context->instID[0];
      if (inst != RTC_INVALID_GEOMETRY_ID && inst >= 1 && inst - 1 < scene.instance_count() &&
          !scene.instance(inst - 1).identity)
        ctx.xf = &scene.instance(inst - 1).xf;
      if (program->cutout_hides(ctx, scene.material(material))) args->valid[i] = 0;
    } else if (scene.material_cutout_hides(material)) {
      args->valid[i] = 0;
    }
  }
}

Scene::Scene() {
  device_ = rtcNewDevice(nullptr);
  if (!device_) throw std::runtime_error("Embree: could not create a device");
  rtcSetDeviceErrorFunction(device_, error_callback, nullptr);
  top_ = rtcNewScene(device_);
  rtcSetSceneBuildQuality(top_, RTC_BUILD_QUALITY_MEDIUM);
}

Scene::~Scene() {
  for (auto &inst : instances_)
    if (inst.geometry) rtcReleaseGeometry(inst.geometry);
  for (auto &m : meshes_)
    if (m->blas) rtcReleaseScene(m->blas);
  if (light_geometry_) rtcReleaseGeometry(light_geometry_);
  if (top_) rtcReleaseScene(top_);
  if (device_) rtcReleaseDevice(device_);
}

uint32_t Scene::add_mesh(Mesh mesh) {
  const size_t t = mesh.material_ids.size();
  if (mesh.triangles.size() != 3 * t) throw std::invalid_argument("triangles and material_ids disagree");
  for (uint32_t idx : mesh.triangles)
    if (idx >= mesh.points.size())
      throw std::invalid_argument("triangle index " + std::to_string(idx) + " out of range (" +
                                  std::to_string(mesh.points.size()) + " points)");
  for (const Vec3 &p : mesh.points)
    if (!is_finite(p)) throw std::invalid_argument("mesh has a non-finite point");
  for (uint32_t m : mesh.material_ids)
    if (m >= materials_.size()) throw std::invalid_argument("material id out of range");
  if (!mesh.normals.empty() && mesh.normals.size() != 3 * t) throw std::invalid_argument("normals must be per corner");
  if (!mesh.uvs.empty() && mesh.uvs.size() != 3 * t) throw std::invalid_argument("uvs must be per corner");
  if (!mesh.colors.empty() && mesh.colors.size() != 3 * t) throw std::invalid_argument("colors must be per corner");
  if (!mesh.tangents.empty() && mesh.tangents.size() != 12 * t) throw std::invalid_argument("tangents must be (T,3,4)");
  for (const MeshPrimvar &p : mesh.primvars)
    if (p.components < 1 || p.components > 4 || p.values.size() != 3 * t * size_t(p.components))
      throw std::invalid_argument("primvars must be (T,3,k) with k in 1..4");
  auto m = std::make_unique<Mesh>(std::move(mesh));
  m->used_materials = m->material_ids;
  std::sort(m->used_materials.begin(), m->used_materials.end());
  m->used_materials.erase(std::unique(m->used_materials.begin(), m->used_materials.end()),
                          m->used_materials.end());
  m->owner = this;
  m->dirty = true;
  meshes_.push_back(std::move(m));
  return uint32_t(meshes_.size() - 1);
}

void Scene::set_mesh_points(uint32_t id, std::vector<Vec3> points, std::vector<Vec3> normals) {
  Mesh &m = *meshes_.at(id);
  if (points.size() != m.points.size()) throw std::invalid_argument("point count changed");
  for (const Vec3 &p : points)
    if (!is_finite(p)) throw std::invalid_argument("mesh has a non-finite point");
  m.points = std::move(points);
  if (!normals.empty()) m.normals = std::move(normals);
  m.dirty = true;
  for (auto &inst : instances_)
    if (inst.mesh == id) inst.dirty = true;
  lights_dirty_ = true;
}

namespace {
std::shared_ptr<const ShadingProgram> compiled(const ShadingProgram *program,
                                               MaterialKind kind = MaterialKind::preview_surface) {
  if (!program) return nullptr;
  auto p = std::make_shared<ShadingProgram>(*program);
  p->compile(kind);
  return p;
}

// What materials_ holds for an OpenPBR material: its emission alone (the emitter scan and
// the lights read it), nothing the cut-out filter or the lanes would act on.
PreviewSurface openpbr_stand_in(const OpenPbrSurface &m) {
  PreviewSurface s;
  s.emissive_color = m.emission_radiance();
  return s;
}

// The BSDF's per-material constants, unless the program drives an input they read.
std::shared_ptr<const OpenPbrConstants> constants_of(const OpenPbrSurface &m, const ShadingProgram *compiled) {
  if (compiled && compiled->binds_openpbr_constants()) return nullptr;
  return std::make_shared<const OpenPbrConstants>(openpbr_constants(m));
}
}  // namespace

uint32_t Scene::add_material(const PreviewSurface &m, const ShadingProgram *program) {
  auto p = compiled(program);
  materials_.push_back(m);
  programs_.push_back(std::move(p));
  openpbr_.push_back(nullptr);
  openpbr_constants_.push_back(nullptr);
  lights_dirty_ = true;
  return uint32_t(materials_.size() - 1);
}

uint32_t Scene::add_material(const OpenPbrSurface &m, const ShadingProgram *program) {
  auto p = compiled(program, MaterialKind::openpbr);
  warn_openpbr_approximations(m);
  materials_.push_back(openpbr_stand_in(m));
  programs_.push_back(std::move(p));
  openpbr_.push_back(std::make_shared<const OpenPbrSurface>(m));
  openpbr_constants_.push_back(constants_of(m, programs_.back().get()));
  lights_dirty_ = true;
  return uint32_t(materials_.size() - 1);
}

void Scene::set_material(uint32_t id, const OpenPbrSurface &m, const ShadingProgram *program) {
  auto p = compiled(program, MaterialKind::openpbr);
  warn_openpbr_approximations(m);
  materials_.at(id) = openpbr_stand_in(m);
  programs_.at(id) = std::move(p);
  openpbr_.at(id) = std::make_shared<const OpenPbrSurface>(m);
  openpbr_constants_.at(id) = constants_of(m, programs_.at(id).get());
  lights_dirty_ = true;
  for (auto &mesh : meshes_) mesh->dirty = true;
  for (auto &inst : instances_) inst.dirty = true;
}

void Scene::set_material(uint32_t id, const PreviewSurface &m, const ShadingProgram *program) {
  auto p = compiled(program);
  materials_.at(id) = m;
  programs_.at(id) = std::move(p);
  openpbr_.at(id) = nullptr;
  openpbr_constants_.at(id) = nullptr;
  lights_dirty_ = true;
  for (auto &mesh : meshes_) mesh->dirty = true;  // cut-out filters may change
  for (auto &inst : instances_) inst.dirty = true;
}

bool Scene::material_cutout_hides(uint32_t material) const {
  const PreviewSurface &m = materials_[material];
  return m.is_cutout() && m.opacity < m.opacity_threshold;
}

uint32_t Scene::add_instance(uint32_t mesh, const double *xform, int32_t prim_id, int32_t instance_id,
                             bool double_sided, bool left_handed) {
  if (mesh >= meshes_.size()) throw std::invalid_argument("unknown mesh id");
  Instance inst;
  inst.mesh = mesh;
  inst.xf = Transform::from_usd(xform);
  inst.identity = inst.xf.is_identity();
  inst.prim_id = prim_id;
  inst.instance_id = instance_id;
  inst.double_sided = double_sided;
  inst.flip = left_handed != (inst.xf.det < 0);
  instances_.push_back(inst);
  lights_dirty_ = top_dirty_ = true;
  return uint32_t(instances_.size() - 1);
}

void Scene::set_instance_transform(uint32_t id, const double *xform) {
  Instance &inst = instances_.at(id);
  bool left_handed = inst.flip != (inst.xf.det < 0);
  inst.xf = Transform::from_usd(xform);
  inst.identity = inst.xf.is_identity();
  inst.flip = left_handed != (inst.xf.det < 0);
  inst.dirty = true;
  lights_dirty_ = top_dirty_ = true;
}

namespace {
void check_volume_grids(const VolumeInstance &v) {
  if (v.density && v.density->value_type() != VolumeGrid::ValueType::float_scalar)
    throw std::invalid_argument("the density grid '" + v.density->name() + "' must hold floats");
  if (v.temperature && v.temperature->value_type() != VolumeGrid::ValueType::float_scalar)
    throw std::invalid_argument("the temperature grid '" + v.temperature->name() + "' must hold floats");
  if (v.emission && v.emission->value_type() != VolumeGrid::ValueType::float_scalar)
    throw std::invalid_argument("the emission grid '" + v.emission->name() + "' must hold floats");
  if (v.color && v.color->value_type() != VolumeGrid::ValueType::vec3)
    throw std::invalid_argument("the color grid '" + v.color->name() + "' must hold vec3s");
}
}  // namespace

uint32_t Scene::add_volume(VolumeInstance v, const double *xform) {
  if (v.empty()) throw std::invalid_argument("a volume needs a density grid or bounds");
  check_volume_grids(v);
  v.set_transform(xform);
  volumes_.push_back(std::move(v));
  return uint32_t(volumes_.size() - 1);
}

void Scene::set_volume(uint32_t id, VolumeInstance v, const double *xform) {
  if (id >= volumes_.size()) throw std::invalid_argument("unknown volume id");
  check_volume_grids(v);
  v.set_transform(xform);
  volumes_[id] = std::move(v);
}

void Scene::set_volume_transform(uint32_t id, const double *xform) { volumes_.at(id).set_transform(xform); }

void Scene::set_blackbody_table(std::vector<Vec3> rgb, float max_kelvin) {
  blackbody_.rgb = std::move(rgb);
  blackbody_.max_kelvin = max_kelvin;
}

uint32_t Scene::add_light(const Light &l) {
  authored_lights_.push_back(l);
  lights_dirty_ = true;
  return uint32_t(authored_lights_.size() - 1);
}

void Scene::set_light(uint32_t id, const Light &l) {
  authored_lights_.at(id) = l;
  lights_dirty_ = true;
}

void Scene::build_mesh(Mesh &m) {
  if (m.blas) rtcReleaseScene(m.blas);
  m.blas = rtcNewScene(device_);
  rtcSetSceneBuildQuality(m.blas, RTC_BUILD_QUALITY_MEDIUM);
  Vec3 lo(kInf), hi(-kInf);
  for (const Vec3 &p : m.points) lo = vmin(lo, p), hi = vmax(hi, p);
  m.bounds_lo = lo;
  m.bounds_hi = hi;
  m.face_normals.resize(m.triangle_count());
  for (size_t t = 0; t < m.triangle_count(); ++t) {
    const Vec3 p0 = m.points[m.triangles[3 * t]], p1 = m.points[m.triangles[3 * t + 1]];
    m.face_normals[t] = normalize(cross(p1 - p0, m.points[m.triangles[3 * t + 2]] - p0));
  }
  RTCGeometry g = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto *v = static_cast<float *>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                         3 * sizeof(float), m.points.size()));
  for (size_t i = 0; i < m.points.size(); ++i) {
    v[3 * i] = m.points[i].x, v[3 * i + 1] = m.points[i].y, v[3 * i + 2] = m.points[i].z;
  }
  auto *idx = static_cast<uint32_t *>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                              3 * sizeof(uint32_t), m.triangle_count()));
  std::copy(m.triangles.begin(), m.triangles.end(), idx);
  m.has_cutout = false;
  for (uint32_t mat : m.used_materials)
    if (materials_[mat].is_cutout() || (programs_[mat] && programs_[mat]->has_cutout(materials_[mat])))
      m.has_cutout = true;
  if (m.has_cutout) {
    rtcSetGeometryUserData(g, &m);
    rtcSetGeometryIntersectFilterFunction(g, mesh_cutout_filter);
    rtcSetGeometryOccludedFilterFunction(g, mesh_cutout_filter);
  }
  rtcCommitGeometry(g);
  rtcAttachGeometry(m.blas, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(m.blas);
  m.dirty = false;
}

void Scene::commit() {
  // Each mesh's BVH is independent of the others: build them in parallel.
  std::vector<uint32_t> dirty;
  for (uint32_t i = 0; i < meshes_.size(); ++i)
    if (meshes_[i]->dirty) dirty.push_back(i);
  tbb::parallel_for(size_t(0), dirty.size(), [&](size_t k) { build_mesh(*meshes_[dirty[k]]); });
  if (!dirty.empty()) {
    std::vector<bool> rebuilt(meshes_.size(), false);
    for (uint32_t i : dirty) rebuilt[i] = true;
    for (auto &inst : instances_)
      if (rebuilt[inst.mesh]) inst.dirty = true;
  }
  for (uint32_t i = 0; i < instances_.size(); ++i) {
    Instance &inst = instances_[i];
    if (!inst.dirty) continue;
    if (!inst.geometry) {
      inst.geometry = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_INSTANCE);
      rtcAttachGeometryByID(top_, inst.geometry, i + 1);
    }
    rtcSetGeometryInstancedScene(inst.geometry, meshes_[inst.mesh]->blas);
    rtcSetGeometryTimeStepCount(inst.geometry, 1);
    rtcSetGeometryTransform(inst.geometry, 0, RTC_FORMAT_FLOAT3X4_ROW_MAJOR, &inst.xf.m[0][0]);
    rtcCommitGeometry(inst.geometry);
    inst.dirty = false;
    top_dirty_ = true;
  }
  // Mesh arrays may have moved (new points, new meshes): every view is rebuilt.
  instance_views_.resize(instances_.size());
  for (size_t i = 0; i < instances_.size(); ++i) {
    const Instance &inst = instances_[i];
    const Mesh &m = *meshes_[inst.mesh];
    InstanceView &v = instance_views_[i];
    v.triangles = m.triangles.data();
    v.points = m.points.data();
    v.face_normals = m.face_normals.data();
    v.material_ids = m.material_ids.data();
    v.plain = inst.identity && m.normals.empty() && m.uvs.empty() && m.colors.empty();
    v.flip = inst.flip;
  }
  if (lights_dirty_) build_lights();
  if (top_dirty_) {
    rtcCommitScene(top_);
    top_dirty_ = false;
  }
}

size_t Scene::triangle_count() const {
  size_t n = 0;
  for (const Instance &inst : instances_) n += meshes_[inst.mesh]->triangle_count();
  return n;
}

}  // namespace tessera
