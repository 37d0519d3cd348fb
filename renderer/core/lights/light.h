// UsdLux lights in the core: the authored description (`Light`, filled by the delegate)
// and the prepared, world-space form (`LightInstance`) that the integrator samples.
// Each light type lives in its own file (sphere.cpp, rect.cpp, ...) with its sampling,
// pdf, intersection, radiance and power.
#pragma once

#include <cstdint>
#include <vector>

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
  //  triangle: p0 p1 p2, n normal, u centroid.
  Vec3 p0, p1, p2, u, v, n;
  float radius = 0, area = 0, cos_max = 1, solid_angle = 0;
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

// Builds the world-space form of an authored light, applying UsdLux `normalize` and
// `treatAsPoint`. Returns false for a light that emits nothing.
bool prepare_light(const Light &authored, LightInstance *out);

bool sample_light(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out);
// Solid-angle density of sampling direction wi from p, which hits the light at
// distance `dist` (ignored for distant and dome).
float light_pdf(const LightInstance &l, Vec3 p, Vec3 wi, float dist);
// Radiance leaving the light towards -wi at the point hit at distance `dist` along wi.
Vec3 light_radiance(const LightInstance &l, Vec3 wi, float dist);
// Ray intersection with an area light's surface (sphere, rect, disk, cylinder).
bool intersect_light(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t);
// Emitted power (luminance-weighted watts-equivalent); scene_radius bounds infinite lights.
float light_power(const LightInstance &l, float scene_radius);
// Axis-aligned bounds of an area light, for the BVH.
void light_bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi);
bool is_infinite(const LightInstance &l);

// Per-type entry points (one file each).
bool prepare_sphere(const Light &, const struct Transform &, LightInstance *);
bool sample_sphere(const LightInstance &, Vec3, Vec2, LightSample *);
float pdf_sphere(const LightInstance &, Vec3, Vec3, float);
bool intersect_sphere(const LightInstance &, Vec3, Vec3, float, float, float *);

bool prepare_rect(const Light &, const struct Transform &, LightInstance *);
bool sample_rect(const LightInstance &, Vec3, Vec2, LightSample *);
float pdf_rect(const LightInstance &, Vec3, Vec3, float);
bool intersect_rect(const LightInstance &, Vec3, Vec3, float, float, float *);

bool prepare_disk(const Light &, const struct Transform &, LightInstance *);
bool sample_disk(const LightInstance &, Vec3, Vec2, LightSample *);
bool intersect_disk(const LightInstance &, Vec3, Vec3, float, float, float *);

bool prepare_cylinder(const Light &, const struct Transform &, LightInstance *);
bool sample_cylinder(const LightInstance &, Vec3, Vec2, LightSample *);
bool intersect_cylinder(const LightInstance &, Vec3, Vec3, float, float, float *);

bool prepare_distant(const Light &, const struct Transform &, LightInstance *);
bool sample_distant(const LightInstance &, Vec3, Vec2, LightSample *);
float pdf_distant(const LightInstance &, Vec3);

bool sample_dome(const LightInstance &, Vec3, Vec2, LightSample *);

bool sample_triangle(const LightInstance &, Vec3, Vec2, LightSample *);
// An emissive triangle whose area is below this times the squared distance from the
// shading point to its centroid looks nearly the same from every point of it: it is
// sampled by area there, which is as good and skips the spherical trigonometry.
constexpr float kNearTriangle = 0.1f;
float pdf_triangle(const LightInstance &, Vec3, Vec3, float);

// Area-measure sampling converted to solid angle: shared by disk, cylinder and triangles.
inline float area_pdf_to_solid_angle(float area, float dist, float cos_light) {
  if (area <= 0 || cos_light <= 0) return 0;
  return dist * dist / (cos_light * area);
}
// Fills a light sample for point q, drawn uniformly on the light's area, with surface
// normal n there (both sides emit when two_sided).
bool area_sample(const LightInstance &l, Vec3 p, Vec3 q, Vec3 n, bool two_sided, LightSample *out);

}  // namespace tessera
