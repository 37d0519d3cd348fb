#include "geometry/scene.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstring>

#include <stdexcept>
#include <string>

namespace tessera {

namespace {

// Embree's context, extended with what the callbacks need to know about the ray.
struct TraceContext {
  RTCIntersectContext base;
  const Scene *scene;
  bool camera_ray;
  // Packets that mix camera and other rays mark each camera ray in its id instead.
  bool camera_ray_per_lane = false;
};
constexpr unsigned kCameraRayId = 0x80000000U;

// Instances live at geometry ID index + 1; ID 0 holds the area lights.
constexpr unsigned kLightGeometryId = 0;

bool is_area_light(const LightInstance &l) {
  return !l.delta && (l.kind == LightKind::sphere || l.kind == LightKind::rect ||
                      l.kind == LightKind::disk || l.kind == LightKind::cylinder);
}

void error_callback(void *, RTCError code, const char *message) {
  // Embree errors are programming errors on our side; surface them loudly.
  throw std::runtime_error(std::string("Embree error ") + std::to_string(int(code)) + ": " +
                           (message ? message : ""));
}

}  // namespace

struct LightGeometryData {
  const Scene *scene;
  const std::vector<LightInstance> *lights;
  const std::vector<uint32_t> *area;
};

static void area_light_bounds(const RTCBoundsFunctionArguments *args) {
  auto *data = static_cast<const LightGeometryData *>(args->geometryUserPtr);
  const LightInstance &l = (*data->lights)[(*data->area)[args->primID]];
  Vec3 lo, hi;
  light_bounds(l, &lo, &hi);
  RTCBounds *b = args->bounds_o;
  b->lower_x = lo.x, b->lower_y = lo.y, b->lower_z = lo.z;
  b->upper_x = hi.x, b->upper_y = hi.y, b->upper_z = hi.z;
}

void light_geometry_intersect(const RTCIntersectFunctionNArguments *args) {
  auto *data = static_cast<const LightGeometryData *>(args->geometryUserPtr);
  auto *ctx = reinterpret_cast<const TraceContext *>(args->context);
  const LightInstance &l = (*data->lights)[(*data->area)[args->primID]];
  if (ctx->camera_ray && !l.camera_visible) return;
  // N rays (1 for single rays, the packet width for packets), each in its own lane.
  const unsigned N = args->N;
  RTCRayN *ray = RTCRayHitN_RayN(args->rayhit, N);
  RTCHitN *hit = RTCRayHitN_HitN(args->rayhit, N);
  for (unsigned i = 0; i < N; ++i) {
    if (!args->valid[i]) continue;
    if (ctx->camera_ray_per_lane && (RTCRayN_id(ray, N, i) & kCameraRayId) && !l.camera_visible) continue;
    Vec3 o(RTCRayN_org_x(ray, N, i), RTCRayN_org_y(ray, N, i), RTCRayN_org_z(ray, N, i));
    Vec3 d(RTCRayN_dir_x(ray, N, i), RTCRayN_dir_y(ray, N, i), RTCRayN_dir_z(ray, N, i));
    float t;
    if (!intersect_light(l, o, d, RTCRayN_tnear(ray, N, i), RTCRayN_tfar(ray, N, i), &t)) continue;
    RTCRayN_tfar(ray, N, i) = t;
    RTCHitN_geomID(hit, N, i) = args->geomID;
    RTCHitN_primID(hit, N, i) = args->primID;
    RTCHitN_instID(hit, N, i, 0) = args->context->instID[0];
    RTCHitN_u(hit, N, i) = RTCHitN_v(hit, N, i) = 0;
    RTCHitN_Ng_x(hit, N, i) = RTCHitN_Ng_y(hit, N, i) = 0;
    RTCHitN_Ng_z(hit, N, i) = 1;
  }
}

// Lights cast no shadows: shadow rays pass through them.
static void light_geometry_occluded(const RTCOccludedFunctionNArguments *) {}

// opacityThreshold cut-outs: the surface is absent where opacity < threshold.
void mesh_cutout_filter(const RTCFilterFunctionNArguments *args) {
  auto *mesh = static_cast<const Mesh *>(args->geometryUserPtr);
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] != -1) continue;
    unsigned prim = RTCHitN_primID(args->hit, args->N, i);
    if (mesh->owner->material_cutout_hides(mesh->material_ids[prim])) args->valid[i] = 0;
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

uint32_t Scene::add_material(const PreviewSurface &m) {
  materials_.push_back(m);
  lights_dirty_ = true;
  return uint32_t(materials_.size() - 1);
}

void Scene::set_material(uint32_t id, const PreviewSurface &m) {
  materials_.at(id) = m;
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
    if (materials_[mat].is_cutout()) m.has_cutout = true;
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

void Scene::build_lights() {
  // Bounds first: infinite lights weigh their power by the scene's size.
  // The world box of each instance's object box: conservative, and O(instances).
  Vec3 lo(kInf), hi(-kInf);
  for (const Instance &inst : instances_) {
    const Mesh &m = *meshes_[inst.mesh];
    if (m.points.empty()) continue;
    for (int corner = 0; corner < 8; ++corner) {
      Vec3 c((corner & 1) ? m.bounds_hi.x : m.bounds_lo.x, (corner & 2) ? m.bounds_hi.y : m.bounds_lo.y,
             (corner & 4) ? m.bounds_hi.z : m.bounds_lo.z);
      Vec3 w = inst.xf.point(c);
      lo = vmin(lo, w);
      hi = vmax(hi, w);
    }
  }
  if (instances_.empty()) lo = hi = Vec3(0);
  bounds_lo_ = lo;
  bounds_hi_ = hi;
  scene_radius_ = std::max(1e-3f, 0.5f * length(hi - lo));

  lights_.clear();
  area_lights_.clear();
  infinite_lights_.clear();
  for (const Light &a : authored_lights_) {
    LightInstance l;
    if (!prepare_light(a, &l)) continue;
    uint32_t index = uint32_t(lights_.size());
    if (is_area_light(l)) area_lights_.push_back(index);
    if (is_infinite(l)) infinite_lights_.push_back(index);
    lights_.push_back(l);
  }
  instance_triangle_lights_.assign(instances_.size(), {});
  for (uint32_t i = 0; i < instances_.size(); ++i) {
    const Instance &inst = instances_[i];
    const Mesh &m = *meshes_[inst.mesh];
    bool emissive = false;
    for (uint32_t id : m.used_materials) emissive |= materials_[id].is_emissive();
    if (!emissive) continue;
    for (uint32_t t = 0; t < m.triangle_count(); ++t) {
      const PreviewSurface &mat = materials_[m.material_ids[t]];
      // A non-finite emission would poison light selection for the whole scene.
      if (!mat.is_emissive() || !is_finite(mat.emissive_color)) continue;
      LightInstance l{};
      if (!TriangleLight::prepare(inst.xf.point(m.points[m.triangles[3 * t]]),
                                  inst.xf.point(m.points[m.triangles[3 * t + 1]]),
                                  inst.xf.point(m.points[m.triangles[3 * t + 2]]), inst.flip, inst.double_sided,
                                  mat.emissive_color, &l))
        continue;
      l.instance = i;
      l.triangle = t;
      l.prim_id = inst.prim_id;
      if (instance_triangle_lights_[i].empty()) instance_triangle_lights_[i].assign(m.triangle_count(), -1);
      instance_triangle_lights_[i][t] = int32_t(lights_.size());
      lights_.push_back(l);
    }
  }
  std::vector<float> power(lights_.size());
  for (size_t i = 0; i < lights_.size(); ++i) power[i] = light_power(lights_[i], scene_radius_);
  light_table_ = AliasTable(power);

  if (light_geometry_) {
    rtcDetachGeometry(top_, kLightGeometryId);
    rtcReleaseGeometry(light_geometry_);
    light_geometry_ = nullptr;
  }
  if (!light_data_)
    light_data_ = std::make_unique<LightGeometryData>(LightGeometryData{this, &lights_, &area_lights_});
  LightGeometryData *data = light_data_.get();
  if (!area_lights_.empty()) {
    light_geometry_ = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_USER);
    rtcSetGeometryUserPrimitiveCount(light_geometry_, unsigned(area_lights_.size()));
    rtcSetGeometryUserData(light_geometry_, data);
    rtcSetGeometryBoundsFunction(light_geometry_, area_light_bounds, nullptr);
    rtcSetGeometryIntersectFunction(light_geometry_, light_geometry_intersect);
    rtcSetGeometryOccludedFunction(light_geometry_, light_geometry_occluded);
    rtcCommitGeometry(light_geometry_);
    rtcAttachGeometryByID(top_, light_geometry_, kLightGeometryId);
  }
  top_dirty_ = true;
  lights_dirty_ = false;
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

Hit Scene::intersect(const Ray &ray, bool camera_ray) const {
  TraceContext ctx;
  rtcInitIntersectContext(&ctx.base);
  ctx.scene = this;
  ctx.camera_ray = camera_ray;
  RTCRayHit rh;
  rh.ray.org_x = ray.o.x, rh.ray.org_y = ray.o.y, rh.ray.org_z = ray.o.z;
  rh.ray.dir_x = ray.d.x, rh.ray.dir_y = ray.d.y, rh.ray.dir_z = ray.d.z;
  rh.ray.tnear = ray.tmin;
  rh.ray.tfar = ray.tmax;
  rh.ray.mask = 0xFFFFFFFF;
  rh.ray.flags = 0;
  rh.ray.time = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(top_, &ctx.base, &rh);
  return make_hit(rh.hit.geomID, rh.hit.instID[0], rh.hit.primID, rh.hit.u, rh.hit.v, rh.ray.tfar);
}

Hit Scene::make_hit(unsigned geom_id, unsigned inst_id, unsigned prim_id, float u, float v, float t) const {
  Hit h;
  if (geom_id == RTC_INVALID_GEOMETRY_ID) return h;
  h.t = t;
  if (inst_id != RTC_INVALID_GEOMETRY_ID) {
    h.kind = Hit::surface;
    h.instance = inst_id - 1;
    h.triangle = prim_id;
    h.b1 = u;
    h.b2 = v;
  } else {
    h.kind = Hit::light;
    h.light_index = area_lights_[prim_id];
  }
  return h;
}

namespace {
// One RTCRayHit16 lane from a Ray; unused lanes repeat a valid ray, masked off.
void pack_ray(const Ray &r, int i, unsigned id, RTCRayHit16 *rh) {
  Scene::set_packet_ray(rh->ray, i, r);
  rh->ray.mask[i] = 0xFFFFFFFF;
  rh->ray.flags[i] = 0;
  rh->ray.time[i] = 0;
  rh->ray.id[i] = id;
  rh->hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
  rh->hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
}
}  // namespace

void Scene::intersect_coherent(RTCRayHit16 &rh, int count, bool camera_ray) const {
  TraceContext ctx;
  rtcInitIntersectContext(&ctx.base);
  ctx.base.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  ctx.scene = this;
  ctx.camera_ray = camera_ray;
  alignas(64) int valid[kPacketSize];
  for (int i = 0; i < kPacketSize; ++i) {
    valid[i] = i < count ? -1 : 0;
    rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
  }
  rtcIntersect16(valid, top_, &ctx.base, &rh);
}

void Scene::intersect_packet(const Ray *rays, int count, bool camera_ray, Hit *hits) const {
  alignas(64) RTCRayHit16 rh;
  for (int i = 0; i < kPacketSize; ++i) pack_ray(rays[i < count ? i : 0], i, unsigned(i), &rh);
  intersect_coherent(rh, count, camera_ray);
  for (int i = 0; i < count; ++i) hits[i] = lane_hit(rh, i);
}

void Scene::prepare_packet(RTCRay16 &r) {
  for (int i = 0; i < kPacketSize; ++i) {
    r.mask[i] = 0xFFFFFFFF;
    r.flags[i] = 0;
    r.time[i] = 0;
    r.id[i] = unsigned(i);
  }
}

namespace {
// Embree's valid mask from a lane bit set.
void valid_lanes(uint32_t active, int *valid) {
  for (int i = 0; i < Scene::kPacketSize; ++i) valid[i] = -int(active >> i & 1);
}
}  // namespace

void Scene::intersect_lanes(RTCRayHit16 &rh, uint32_t active, uint32_t camera_rays) const {
  TraceContext ctx;
  rtcInitIntersectContext(&ctx.base);
  ctx.scene = this;
  ctx.camera_ray = false;
  ctx.camera_ray_per_lane = true;
  alignas(64) int valid[kPacketSize];
  valid_lanes(active, valid);
  // Only the area lights' intersector reads the camera flag in the ray's id.
  for (int i = 0; i < kPacketSize; ++i) rh.ray.id[i] = unsigned(i) | ((camera_rays >> i & 1) ? kCameraRayId : 0);
  rtcIntersect16(valid, top_, &ctx.base, &rh);
}

bool Scene::occluded(Vec3 o, Vec3 d, float tmax) const {
  TraceContext ctx;
  rtcInitIntersectContext(&ctx.base);
  ctx.scene = this;
  ctx.camera_ray = false;
  RTCRay r;
  r.org_x = o.x, r.org_y = o.y, r.org_z = o.z;
  r.dir_x = d.x, r.dir_y = d.y, r.dir_z = d.z;
  r.tnear = 0;
  r.tfar = tmax;
  r.mask = 0xFFFFFFFF;
  r.flags = 0;
  r.time = 0;
  rtcOccluded1(top_, &ctx.base, &r);
  return r.tfar < 0;
}

void Scene::occluded_lanes(RTCRay16 &r, uint32_t active) const {
  TraceContext ctx;
  rtcInitIntersectContext(&ctx.base);
  ctx.scene = this;
  ctx.camera_ray = false;
  alignas(64) int valid[kPacketSize];
  valid_lanes(active, valid);
  rtcOccluded16(valid, top_, &ctx.base, &r);
}

// integrator/path_stream.cpp's lane_vertex repeats this for identity instances of meshes
// with no per-corner data.
SurfacePoint Scene::surface_point(const Ray &ray, const Hit &hit) const {
  const Instance &inst = instances_[hit.instance];
  const Mesh &m = *meshes_[inst.mesh];
  const uint32_t t = hit.triangle;
  const float b1 = hit.b1, b2 = hit.b2, b0 = 1 - b1 - b2;
  // Most prims of a flattened stage sit at the origin: skip their transforms.
  auto to_world = [&](Vec3 p) { return inst.identity ? p : inst.xf.point(p); };
  const Vec3 p0 = to_world(m.points[m.triangles[3 * t]]);
  const Vec3 p1 = to_world(m.points[m.triangles[3 * t + 1]]);
  const Vec3 p2 = to_world(m.points[m.triangles[3 * t + 2]]);
  SurfacePoint sp;
  // Interpolating the vertices is more precise than o + t d far from the origin.
  sp.p = p0 * b0 + p1 * b1 + p2 * b2;
  // The same normal as the identity instance's precomputed one, bit for bit.
  Vec3 ng = inst.identity ? m.face_normals[t] : normalize(cross(p1 - p0, p2 - p0));
  if (inst.flip) ng = -ng;
  sp.ng = ng;
  sp.ns = ng;
  if (!m.normals.empty()) {
    Vec3 n = m.normals[3 * t] * b0 + m.normals[3 * t + 1] * b1 + m.normals[3 * t + 2] * b2;
    if (!inst.identity) n = inst.xf.normal(n);
    float len = length(n);
    if (len > 0 && std::isfinite(len)) {
      n = n / len;
      sp.ns = dot(n, ng) < 0 ? -n : n;
    }
  }
  if (!m.uvs.empty()) {
    Vec2 uv0 = m.uvs[3 * t], uv1 = m.uvs[3 * t + 1], uv2 = m.uvs[3 * t + 2];
    sp.uv = {uv0.x * b0 + uv1.x * b1 + uv2.x * b2, uv0.y * b0 + uv1.y * b1 + uv2.y * b2};
    float du1 = uv1.x - uv0.x, dv1 = uv1.y - uv0.y, du2 = uv2.x - uv0.x, dv2 = uv2.y - uv0.y;
    float det = difference_of_products(du1, dv2, dv1, du2);
    if (std::fabs(det) > 1e-12f) sp.dpdu = ((p1 - p0) * dv2 - (p2 - p0) * dv1) / det;
  }
  if (!m.colors.empty())
    sp.vertex_color = m.colors[3 * t] * b0 + m.colors[3 * t + 1] * b1 + m.colors[3 * t + 2] * b2;
  sp.material = m.material_ids[t];
  sp.front = dot(ray.d, ng) < 0;
  return sp;
}

int32_t Scene::triangle_light(uint32_t instance, uint32_t triangle) const {
  const auto &v = instance_triangle_lights_[instance];
  return v.empty() ? -1 : v[triangle];
}

size_t Scene::triangle_count() const {
  size_t n = 0;
  for (const Instance &inst : instances_) n += meshes_[inst.mesh]->triangle_count();
  return n;
}

}  // namespace tessera
