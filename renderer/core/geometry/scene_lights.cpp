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
  light_textured_.clear();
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
    // A textured emissiveColor (bound to a program) makes its triangles lights too: their
    // power from the program at a few points, their radiance evaluated where NEE samples
    // them (sample_scene_light).
    auto textured = [&](uint32_t id) {
      return programs_[id] && programs_[id]->binds_emission();
    };
    bool emissive = false;
    for (uint32_t id : m.used_materials) emissive |= materials_[id].is_emissive() || textured(id);
    if (!emissive) continue;
    for (uint32_t t = 0; t < m.triangle_count(); ++t) {
      const uint32_t material = m.material_ids[t];
      const bool is_textured = textured(material);
      Vec3 emission = materials_[material].emissive_color;
      if (is_textured) {
        // The mean of the program's emission at the centroid and near each corner: only
        // light selection reads it (a triangle it misses stays reachable by BSDF rays).
        static constexpr float kPoints[4][2] = {{1 / 3.0f, 1 / 3.0f}, {0.1f, 0.1f}, {0.8f, 0.1f}, {0.1f, 0.8f}};
        emission = Vec3(0);
        for (const auto &b : kPoints) emission += textured_emission(m, t, b[0], b[1]) * 0.25f;
      }
      // A non-finite emission would poison light selection for the whole scene.
      if (is_black(emission) || !is_finite(emission)) continue;
      LightInstance l{};
      if (!TriangleLight::prepare(inst.xf.point(m.points[m.triangles[3 * t]]),
                                  inst.xf.point(m.points[m.triangles[3 * t + 1]]),
                                  inst.xf.point(m.points[m.triangles[3 * t + 2]]), inst.flip, inst.double_sided,
                                  emission, &l))
        continue;
      l.instance = i;
      l.triangle = t;
      l.prim_id = inst.prim_id;
      if (instance_triangle_lights_[i].empty()) instance_triangle_lights_[i].assign(m.triangle_count(), -1);
      instance_triangle_lights_[i][t] = int32_t(lights_.size());
      if (is_textured) {
        light_textured_.resize(lights_.size() + 1, 0);
        light_textured_.back() = 1;
      }
      lights_.push_back(l);
    }
  }
  if (!light_textured_.empty()) light_textured_.resize(lights_.size(), 0);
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

Vec3 Scene::textured_emission(const Mesh &m, uint32_t triangle, float b1, float b2) const {
  const uint32_t material = m.material_ids[triangle];
  ShadingContext ctx;
  ctx.mesh = &m;
  ctx.triangle = triangle;
  ctx.b1 = b1;
  ctx.b2 = b2;
  if (openpbr_[material]) {
    OpenPbrSurface pbr = *openpbr_[material];
    programs_[material]->shade(ctx, &pbr);
    const Vec3 e = pbr.emission_radiance();
    return is_finite(e) ? vmax(Vec3(0), e) : Vec3(0);
  }
  PreviewSurface surface = materials_[material];
  programs_[material]->shade(ctx, &surface);
  return is_finite(surface.emissive_color) ? vmax(Vec3(0), surface.emissive_color) : Vec3(0);
}

bool Scene::sample_scene_light(uint32_t index, Vec3 p, Vec2 u, LightSample *ls) const {
  const LightInstance &l = lights_[index];
  if (!sample_light(l, p, u, ls)) return false;
  if (index < light_textured_.size() && light_textured_[index]) {
    // The sampled point's barycentrics on the triangle (its world corners), then the
    // program there, with no footprint (the finest MIP level).
    const Vec3 x = p + ls->wi * ls->dist, e1 = l.p1 - l.p0, e2 = l.p2 - l.p0, v = x - l.p0;
    const float a11 = dot(e1, e1), a12 = dot(e1, e2), a22 = dot(e2, e2);
    const float det = difference_of_products(a11, a22, a12, a12);
    if (!(det > 0)) return false;
    const float r1 = dot(v, e1), r2 = dot(v, e2);
    const float b1 = clamp01(difference_of_products(a22, r1, a12, r2) / det);
    const float b2 = std::min(1 - b1, clamp01(difference_of_products(a11, r2, a12, r1) / det));
    ls->Li = textured_emission(*meshes_[instances_[l.instance].mesh], l.triangle, b1, b2);
  }
  return true;
}

int32_t Scene::triangle_light(uint32_t instance, uint32_t triangle) const {
  const auto &v = instance_triangle_lights_[instance];
  return v.empty() ? -1 : v[triangle];
}


}  // namespace tessera
