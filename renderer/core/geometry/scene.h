// The render scene: meshes (one Embree BLAS each), instances of them (the two-level BVH),
// materials, lights and the camera. Filled by the delegate through the bindings; the
// integrator only reads it. commit() rebuilds exactly what changed since the last one.
// scene.cpp stores and commits, scene_queries.cpp answers rays, scene_lights.cpp builds
// the lights (authored and emissive triangles) and the area lights' geometry.
#pragma once

#include <embree3/rtcore.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "camera/camera.h"
#include "lights/light.h"
#include "materials/openpbr.h"
#include "materials/preview_surface.h"
#include "shading/program.h"
#include "math/vec.h"
#include "sampling/alias_table.h"
#include "volumes/tracking.h"
#include "volumes/volume.h"

namespace tessera {

// A named per-corner primvar: `components` (1..4) floats per corner, 3 corners per triangle.
struct MeshPrimvar {
  uint32_t name = 0;  // intern_primvar_name (shading/program.h)
  int components = 1;
  std::vector<float> values;
};

struct Mesh {
  std::vector<Vec3> points;
  std::vector<uint32_t> triangles;     // 3 per triangle
  std::vector<uint32_t> material_ids;  // 1 per triangle
  std::vector<Vec3> normals;           // 3 per triangle (corners) or empty
  std::vector<Vec2> uvs;               // 3 per triangle or empty
  std::vector<Vec3> colors;            // 3 per triangle or empty
  std::vector<MeshPrimvar> primvars;   // what shading programs read
  std::vector<float> tangents;         // 3 corners x (xyz, handedness w) per triangle, or empty
  // Unit geometric normal per triangle, object space, refreshed with the BLAS: an
  // identity instance's hits read it instead of a cross product and a square root.
  std::vector<Vec3> face_normals;
  RTCScene blas = nullptr;
  Vec3 bounds_lo{0}, bounds_hi{0};     // object space, refreshed with the BLAS
  std::vector<uint32_t> used_materials;  // distinct material_ids, for the emitter scan
  const class Scene *owner = nullptr;  // for the cutout filter's material lookups
  bool dirty = true;
  bool has_cutout = false;
  size_t triangle_count() const { return material_ids.size(); }
};

struct Instance {
  uint32_t mesh = 0;
  Transform xf;
  bool identity = true;  // xf is the identity (its points need no transforming)
  int32_t prim_id = -1, instance_id = -1;
  bool double_sided = true;
  bool flip = false;  // front face is clockwise: leftHanded XOR negative determinant
  RTCGeometry geometry = nullptr;
  bool dirty = true;
};

// An instance's mesh arrays in one place, for the lookups every surface hit makes
// (integrator/path_stream.cpp reads one per lane and vertex). Rebuilt by each commit.
struct InstanceView {
  const uint32_t *triangles = nullptr;
  const Vec3 *points = nullptr;
  const Vec3 *face_normals = nullptr;
  const uint32_t *material_ids = nullptr;
  // An identity instance of a mesh without per-corner normals, uvs or colours: its
  // surface point is the interpolated corners with the face normal.
  bool plain = false;
  bool flip = false;
};

// What a ray found.
struct Hit {
  enum Kind : uint8_t { none, surface, light } kind = none;
  float t = kInf;
  uint32_t instance = 0, triangle = 0, light_index = 0;
  float b1 = 0, b2 = 0;  // barycentrics of corners 1 and 2
};

// Shading data at a surface hit, world space.
struct SurfacePoint {
  Vec3 p;
  Vec3 ng;        // geometric normal on the front side
  Vec3 ns;        // shading normal on the front side
  // The tangent frame of the `normal` input, world space: from `tangents` (dpdv is then
  // w * cross(N, T), MikkTSpace's bitangent) or else dP/du and dP/dv of `uvs`; zero without.
  Vec3 dpdu, dpdv;
  Vec2 uv;
  Vec3 vertex_color{1, 1, 1};
  uint32_t material = 0;
  bool front = true;  // the ray arrived on the front side
};

class Scene {
 public:
  Scene();
  ~Scene();
  Scene(const Scene &) = delete;
  Scene &operator=(const Scene &) = delete;

  uint32_t add_mesh(Mesh mesh);
  void set_mesh_points(uint32_t id, std::vector<Vec3> points, std::vector<Vec3> normals);
  // `program` (may be null) is compiled here (ShadingProgram::compile, which throws).
  uint32_t add_material(const PreviewSurface &m, const ShadingProgram *program = nullptr);
  void set_material(uint32_t id, const PreviewSurface &m, const ShadingProgram *program = nullptr);
  // An OpenPBR material; its program binds OpenPBR parameter names. materials_ holds a
  // stand-in PreviewSurface for it that carries only its emission (for the emitters).
  uint32_t add_material(const OpenPbrSurface &m, const ShadingProgram *program = nullptr);
  void set_material(uint32_t id, const OpenPbrSurface &m, const ShadingProgram *program = nullptr);
  uint32_t add_instance(uint32_t mesh, const double *xform, int32_t prim_id, int32_t instance_id,
                        bool double_sided, bool left_handed);
  void set_instance_transform(uint32_t id, const double *xform);
  uint32_t add_light(const Light &l);
  void set_light(uint32_t id, const Light &l);
  void set_camera(const Camera &c) { camera_ = c; }
  uint32_t add_volume(VolumeInstance v, const double *xform);
  void set_volume_transform(uint32_t id, const double *xform);
  // Replaces a volume's shader and grids (the next frame of a VDB sequence); an empty
  // VolumeInstance keeps the id but holds no medium.
  void set_volume(uint32_t id, VolumeInstance v, const double *xform);
  void set_blackbody_table(std::vector<Vec3> rgb, float max_kelvin);
  VolumeSet volume_set() const { return {&volumes_, &blackbody_}; }
  const std::vector<VolumeInstance> &volumes() const { return volumes_; }
  void commit();

  // Queries (valid after commit).
  Hit intersect(const Ray &ray, bool camera_ray) const;
  // Up to kPacketSize rays at once (Embree's packet traversal, for coherent rays such as
  // one pixel's camera rays): hits[i] is what intersect(rays[i], camera_ray) would find.
  static constexpr int kPacketSize = 16;
  void intersect_packet(const Ray *rays, int count, bool camera_ray, Hit *hits) const;
  // The same query on rays already in Embree's packet (lanes below count; the fields of
  // prepare_packet() set; a lane from count on holds a finite ray, as intersect_packet
  // repeats the first there), its answers left in the packet for lane_hit().
  void intersect_coherent(RTCRayHit16 &rh, int count, bool camera_ray) const;
  // Rays of unrelated paths (not coherent), a packet at a time, in Embree's own layout:
  // the caller keeps a packet and sets each lane's org, dir, tnear and tfar in place, so
  // nothing is copied on the way to Embree. prepare_packet() sets the fields no query
  // changes. A lane that is not traced must still hold a finite ray.
  static void prepare_packet(RTCRay16 &r);
  // Lane i of a packet as a Ray, and back (origin, direction, tnear, tfar).
  static void set_packet_ray(RTCRay16 &r, int i, const Ray &ray) {
    r.org_x[i] = ray.o.x, r.org_y[i] = ray.o.y, r.org_z[i] = ray.o.z;
    r.dir_x[i] = ray.d.x, r.dir_y[i] = ray.d.y, r.dir_z[i] = ray.d.z;
    r.tnear[i] = ray.tmin, r.tfar[i] = ray.tmax;
  }
  static Ray packet_ray(const RTCRay16 &r, int i) {
    Ray ray;
    ray.o = Vec3(r.org_x[i], r.org_y[i], r.org_z[i]);
    ray.d = Vec3(r.dir_x[i], r.dir_y[i], r.dir_z[i]);
    ray.tmin = r.tnear[i];
    ray.tmax = r.tfar[i];
    return ray;
  }
  // Traces the lanes whose bit is set in `active`; those set in `camera_rays` too are
  // camera rays (intersect()'s flag). A traced lane's hit.geomID and hit.instID[0] must
  // be RTC_INVALID_GEOMETRY_ID beforehand. lane_hit() reads a traced lane's answer.
  void intersect_lanes(RTCRayHit16 &rh, uint32_t active, uint32_t camera_rays) const;
  Hit lane_hit(const RTCRayHit16 &rh, int i) const {
    return make_hit(rh.hit.geomID[i], rh.hit.instID[0][i], rh.hit.primID[i], rh.hit.u[i], rh.hit.v[i],
                    rh.ray.tfar[i]);
  }
  bool occluded(Vec3 o, Vec3 d, float tmax) const;
  // occluded() for the lanes set in `active` (from tnear to tfar): a blocked lane's tfar
  // becomes negative, as Embree reports it.
  void occluded_lanes(RTCRay16 &r, uint32_t active) const;
  SurfacePoint surface_point(const Ray &ray, const Hit &hit) const;
  const InstanceView &instance_view(uint32_t id) const { return instance_views_[id]; }

  const Camera &camera() const { return camera_; }
  const PreviewSurface &material(uint32_t id) const { return materials_[id]; }
  // The OpenPBR parameters of an OpenPBR material, null for a PreviewSurface.
  const OpenPbrSurface *openpbr(uint32_t id) const { return openpbr_[id].get(); }
  // What its BSDF derives from the material alone, computed once; null where the program
  // drives an input they read (the BSDF then computes them at each point).
  const OpenPbrConstants *openpbr_constants(uint32_t id) const { return openpbr_constants_[id].get(); }
  MaterialKind material_kind(uint32_t id) const {
    return openpbr_[id] ? MaterialKind::openpbr : MaterialKind::preview_surface;
  }
  // The material's shading program, or null (its inputs are all constants).
  const ShadingProgram *program(uint32_t id) const { return programs_[id].get(); }
  size_t material_count() const { return materials_.size(); }
  const std::vector<LightInstance> &lights() const { return lights_; }
  const AliasTable &light_table() const { return light_table_; }
  const std::vector<uint32_t> &infinite_lights() const { return infinite_lights_; }
  // The lights rays can hit (area lights), by the primitive id of their Embree geometry.
  const std::vector<uint32_t> &area_lights() const { return area_lights_; }
  // sample_light() of lights()[index] from p; a triangle of a textured emissiveColor gets
  // its program's emission at the sampled point. Next-event estimation samples through it.
  bool sample_scene_light(uint32_t index, Vec3 p, Vec2 u, LightSample *ls) const;
  // Whether lights()[index] is a triangle of a textured emitter (the path stream's lanes
  // leave those to sample_scene_light).
  bool light_textured(uint32_t index) const { return index < light_textured_.size() && light_textured_[index]; }
  bool has_textured_lights() const { return !light_textured_.empty(); }
  // Index into lights() of an emissive triangle, or -1.
  int32_t triangle_light(uint32_t instance, uint32_t triangle) const;
  const Instance &instance(uint32_t id) const { return instances_[id]; }
  size_t instance_count() const { return instances_.size(); }
  const Mesh &mesh(uint32_t id) const { return *meshes_[id]; }
  Vec3 bounds_min() const { return bounds_lo_; }
  Vec3 bounds_max() const { return bounds_hi_; }
  float scene_radius() const { return scene_radius_; }
  size_t triangle_count() const;
  bool material_cutout_hides(uint32_t material) const;

 private:
  void build_mesh(Mesh &m);
  void build_lights();
  // The emissiveColor of a textured emitter's program at (b1, b2) of a triangle of m.
  Vec3 textured_emission(const Mesh &m, uint32_t triangle, float b1, float b2) const;

  RTCDevice device_ = nullptr;
  RTCScene top_ = nullptr;
  RTCGeometry light_geometry_ = nullptr;
  std::unique_ptr<struct LightGeometryData> light_data_;  // user data of light_geometry_
  unsigned light_geometry_id_ = RTC_INVALID_GEOMETRY_ID;
  std::vector<std::unique_ptr<Mesh>> meshes_;
  std::vector<Instance> instances_;
  std::vector<InstanceView> instance_views_;
  std::vector<PreviewSurface> materials_;
  std::vector<std::shared_ptr<const ShadingProgram>> programs_;  // per material, or null
  std::vector<std::shared_ptr<const OpenPbrSurface>> openpbr_;   // per material, or null
  std::vector<std::shared_ptr<const OpenPbrConstants>> openpbr_constants_;  // per material, or null
  std::vector<Light> authored_lights_;
  Camera camera_;
  std::vector<VolumeInstance> volumes_;
  BlackbodyTable blackbody_;
  bool lights_dirty_ = true, top_dirty_ = true;

  std::vector<LightInstance> lights_;
  std::vector<uint8_t> light_textured_;  // per light (empty: none is textured)
  std::vector<uint32_t> area_lights_;      // indices into lights_ that rays can hit
  std::vector<uint32_t> infinite_lights_;  // distant and dome
  // The textures the prepared lights point at (LightInstance::texture), held from one
  // build of the lights to the next whatever happens to the authored lights between.
  std::vector<std::shared_ptr<const LightTexture>> light_textures_;
  std::vector<std::vector<int32_t>> instance_triangle_lights_;
  AliasTable light_table_;
  Vec3 bounds_lo_{0}, bounds_hi_{0};
  float scene_radius_ = 1;

  // Embree's answer as a Hit (geometry 0 holds the area lights, instance i is ID i + 1).
  Hit make_hit(unsigned geom_id, unsigned inst_id, unsigned prim_id, float u, float v, float t) const;

  friend void light_geometry_intersect(const struct RTCIntersectFunctionNArguments *);
  friend void mesh_cutout_filter(const struct RTCFilterFunctionNArguments *);
};

}  // namespace tessera
