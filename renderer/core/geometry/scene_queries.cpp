// The scene's ray queries (valid after commit): single rays, coherent packets and the
// path stream's lanes, the hits as Hit, and the shading data at a surface hit.
#include <cmath>

#include "geometry/scene.h"
#include "geometry/scene_embree.h"

namespace tessera {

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
  Vec3 n_object(0);  // the interpolated object-space normal, when there are normals
  if (!m.normals.empty()) {
    Vec3 n = m.normals[3 * t] * b0 + m.normals[3 * t + 1] * b1 + m.normals[3 * t + 2] * b2;
    n_object = n;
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
    if (std::fabs(det) > 1e-12f) {
      sp.dpdu = ((p1 - p0) * dv2 - (p2 - p0) * dv1) / det;
      sp.dpdv = ((p2 - p0) * du1 - (p1 - p0) * du2) / det;
    }
  }
  if (!m.tangents.empty()) {
    // MikkTSpace: the bitangent is w * cross(N, T) in the space the tangents were made in
    // (object space, against the mesh's normal); transformed with T, so that mirroring
    // transforms keep the handedness the author baked.
    const float *c = &m.tangents[12 * size_t(t)];
    const Vec3 tangent = Vec3(c[0], c[1], c[2]) * b0 + Vec3(c[4], c[5], c[6]) * b1 + Vec3(c[8], c[9], c[10]) * b2;
    const float w = c[3] < 0 ? -1.0f : 1.0f;  // one handedness per triangle (its first corner's)
    Vec3 n = n_object;
    if (is_black(n)) {
      const Vec3 q0 = m.points[m.triangles[3 * t]];
      n = cross(m.points[m.triangles[3 * t + 1]] - q0, m.points[m.triangles[3 * t + 2]] - q0);
    }
    const Vec3 bitangent = cross(n, tangent) * w;
    sp.dpdu = inst.identity ? tangent : inst.xf.vector(tangent);
    sp.dpdv = inst.identity ? bitangent : inst.xf.vector(bitangent);
  }
  if (!m.colors.empty())
    sp.vertex_color = m.colors[3 * t] * b0 + m.colors[3 * t + 1] * b1 + m.colors[3 * t + 2] * b2;
  sp.material = m.material_ids[t];
  sp.front = dot(ray.d, ng) < 0;
  return sp;
}

}  // namespace tessera
