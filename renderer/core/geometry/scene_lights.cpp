// The scene's lights: the authored lights prepared, a light for each emissive triangle,
// the power-weighted table that picks one, and the area lights as user geometry that
// rays can hit (Embree calls back into lights/ to bound and intersect them).
#include <algorithm>
#include <memory>

#include "geometry/scene.h"
#include "geometry/scene_embree.h"

namespace tessera {

namespace {

bool is_area_light(const LightInstance &l) {
  return !l.delta && (l.kind == LightKind::sphere || l.kind == LightKind::rect ||
                      l.kind == LightKind::disk || l.kind == LightKind::cylinder);
}

void area_light_bounds(const RTCBoundsFunctionArguments *args) {
  auto *data = static_cast<const LightGeometryData *>(args->geometryUserPtr);
  const LightInstance &l = (*data->lights)[(*data->area)[args->primID]];
  Vec3 lo, hi;
  light_bounds(l, &lo, &hi);
  RTCBounds *b = args->bounds_o;
  b->lower_x = lo.x, b->lower_y = lo.y, b->lower_z = lo.z;
  b->upper_x = hi.x, b->upper_y = hi.y, b->upper_z = hi.z;
}

// Lights cast no shadows: shadow rays pass through them.
void light_geometry_occluded(const RTCOccludedFunctionNArguments *) {}

}  // namespace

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
  light_textures_.clear();
  for (const Light &a : authored_lights_) {
    LightInstance l;
    if (!prepare_light(a, &l)) continue;
    if (a.texture) light_textures_.push_back(a.texture);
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

int32_t Scene::triangle_light(uint32_t instance, uint32_t triangle) const {
  const auto &v = instance_triangle_lights_[instance];
  return v.empty() ? -1 : v[triangle];
}


}  // namespace tessera
