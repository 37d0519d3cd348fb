// UsdLux lights in the core: the authored description (`Light`, filled by the delegate)
// and the prepared, world-space form (`LightInstance`) that the integrator samples.
// Each kind of light lives in its own file (sphere.cpp, rect.cpp, ...), which answers
// every question about it (pbrt-v4's Light interface); light.cpp only dispatches on
// LightInstance::kind.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "lights/light_texture.h"
#include "math/vec.h"

namespace tessera {

enum class LightKind : uint8_t { distant, sphere, rect, disk, cylinder, dome, triangle };

struct Light {
  LightKind kind = LightKind::sphere;
  double xform[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};  // USD row-major
  Vec3 radiance{1, 1, 1};  // color * intensity * 2^exposure * colorTemperature tint
  bool normalize = false;
  float radius = 0.5f, width = 1, height = 1, length = 1, angle = 0.53f;
  bool treat_as_point = false;
  float diffuse = 1, specular = 1;
  bool camera_visible = false;
  int32_t prim_id = -1;
  // `inputs:texture:file` in the rendering space (lights/light_texture.h), or null:
  // a DomeLight's lat-long map, a RectLight's image. It multiplies `radiance`.
  std::shared_ptr<const LightTexture> texture;
};

struct LightInstance {
  LightKind kind;
  Vec3 L;          // emitted radiance after normalisation (or intensity, for delta lights)
  bool delta = false;
  bool two_sided = false;
  bool camera_visible = false;
  float diffuse = 1, specular = 1;
  int32_t prim_id = -1;
  // Geometry, world space. Meaning per kind:
  //  sphere: p0 centre, radius.            rect/disk: p0 centre, u/v half-axes, n normal.
  //  cylinder: p0 centre, u half-axis (length), radius, v/n unit radial frame.
  //  distant: n direction towards the light, cos_max of the cone (1 for delta).
  //  dome: u v n the dome's X Y Z axes in the world (its transform's rotation).
  //  triangle: p0 p1 p2, n normal, u centroid.
  Vec3 p0, p1, p2, u, v, n;
  float radius = 0, area = 0, cos_max = 1, solid_angle = 0;
  // The light's texture (dome, rect), owned by the Scene's table of light textures
  // (or by the authored Light a test entry point prepares), or null.
  const LightTexture *texture = nullptr;
  // Emissive triangles remember where they came from, for MIS on hits.
  uint32_t instance = 0, triangle = 0;
};

struct LightSample {
  Vec3 Li;      // incident radiance (or irradiance-equivalent for delta lights)
  Vec3 wi;      // unit direction from the shading point towards the light
  float dist = 0;   // distance to the sampled point (infinity for distant and dome)
  float pdf = 0;    // solid-angle density (1 for delta lights)
  bool delta = false;
};

// The interface, over every kind.
// Builds the world-space form of an authored light, applying UsdLux `normalize` and
// `treatAsPoint`. Returns false for a light that emits nothing.
bool prepare_light(const Light &authored, LightInstance *out);
// A direction towards the light from p, from u in [0,1)^2.
bool sample_light(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out);
// Solid-angle density of sampling direction wi from p, which hits the light at
// distance `dist` (ignored for distant and dome).
float light_pdf(const LightInstance &l, Vec3 p, Vec3 wi, float dist);
// Radiance leaving the light towards -wi at the point hit at distance `dist` along wi
// from p (textured lights vary across their surface or their directions).
Vec3 light_radiance(const LightInstance &l, Vec3 p, Vec3 wi, float dist);
// Ray intersection with an area light's surface (sphere, rect, disk, cylinder).
bool intersect_light(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t);
// Emitted power (luminance-weighted watts-equivalent); scene_radius bounds infinite lights.
float light_power(const LightInstance &l, float scene_radius);
// Axis-aligned bounds of an area light, for the BVH.
void light_bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi);
bool is_infinite(const LightInstance &l);

// The same interface for one kind, defined in lights/<kind>.cpp. `prepare` fills the
// kind's fields of a LightInstance whose common fields prepare_light has set. Every kind
// declares the same queries; the macro keeps their one list.
#define TESSERA_LIGHT_QUERIES                                                                        \
  static bool sample(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out);                     \
  static float pdf(const LightInstance &l, Vec3 p, Vec3 wi, float dist);                            \
  static Vec3 radiance(const LightInstance &l, Vec3 p, Vec3 wi, float dist);                        \
  static bool intersect(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t);  \
  static float power(const LightInstance &l, float scene_radius);                                   \
  static void bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi);

struct SphereLight {
  static bool prepare(const Light &authored, const Transform &xf, LightInstance *l);
  TESSERA_LIGHT_QUERIES
};
struct RectLight {
  static bool prepare(const Light &authored, const Transform &xf, LightInstance *l);
  TESSERA_LIGHT_QUERIES
};
struct DiskLight {
  static bool prepare(const Light &authored, const Transform &xf, LightInstance *l);
  TESSERA_LIGHT_QUERIES
};
struct CylinderLight {
  static bool prepare(const Light &authored, const Transform &xf, LightInstance *l);
  TESSERA_LIGHT_QUERIES
};
struct DistantLight {
  static bool prepare(const Light &authored, const Transform &xf, LightInstance *l);
  TESSERA_LIGHT_QUERIES
};
struct DomeLight {
  static bool prepare(const Light &authored, const Transform &xf, LightInstance *l);
  TESSERA_LIGHT_QUERIES
};
// One triangle of an emissive mesh: not authored (prepare_light makes none), but built
// by the scene at commit, with this one constructor.
struct TriangleLight {
  // Corners p0 p1 p2 in world space, counter-clockwise seen from the front unless
  // `flip`; the back emits too when `two_sided`. False for a degenerate triangle.
  static bool prepare(Vec3 p0, Vec3 p1, Vec3 p2, bool flip, bool two_sided, Vec3 emission, LightInstance *l);
  TESSERA_LIGHT_QUERIES
};

#undef TESSERA_LIGHT_QUERIES

}  // namespace tessera
