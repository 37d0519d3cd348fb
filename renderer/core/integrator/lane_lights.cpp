#include "integrator/lane_lights.h"

#include "lights/cylinder.h"
#include "lights/disk.h"
#include "lights/distant.h"
#include "lights/dome.h"
#include "lights/rect.h"
#include "lights/spherical_triangle.h"
#include "lights/sphere.h"

namespace tessera {

using lanes::F;
using lanes::I;
using lanes::LaneMath;
using lanes::U;
using lanes::V3;

LightGather::LightGather(const LightInstance *lights, U chosen, I mask)
    : words_(reinterpret_cast<const float *>(lights)), chosen_(chosen), first_((I)chosen * kWords), mask_(mask) {
  const uint32_t bits = lanes::bits(mask);
  if (!bits) return;
  const uint32_t first = chosen[__builtin_ctz(bits)];
  if (lanes::bits(mask & (I)(chosen == first)) == bits) {
    one_words_ = reinterpret_cast<const float *>(&lights[first]);
    one_ = true;
  }
}

std::vector<int32_t> lane_lights(const Scene &scene) {
  const std::vector<LightInstance> &lights = scene.lights();
  std::vector<int32_t> out(lights.size(), 0);
  for (size_t i = 0; i < lights.size(); ++i) {
    const LightInstance &l = lights[i];
    switch (l.kind) {
      case LightKind::triangle: out[i] = !scene.light_textured(uint32_t(i)); break;
      case LightKind::rect: out[i] = l.texture == nullptr; break;
      case LightKind::sphere:
      case LightKind::disk:
      case LightKind::distant:
      case LightKind::dome:
      case LightKind::cylinder: out[i] = 1; break;
    }
  }
  return out;
}

namespace {

#define TESSERA_FIELD(name) light.field(offsetof(LightInstance, name))
#define TESSERA_FIELD3(name) light.field3(offsetof(LightInstance, name))
#define TESSERA_FLAG(name) (light.byte(offsetof(LightInstance, name)) != 0)

I kind_mask(const LightGather &light, LightKind kind) {
  return light.mask() & (light.byte(offsetof(LightInstance, kind)) == int(kind));
}

RectOf<LaneMath> rect(const LightGather &light) {
  return {TESSERA_FIELD3(p0), TESSERA_FIELD3(u), TESSERA_FIELD3(v), TESSERA_FIELD3(n), TESSERA_FIELD(area),
          TESSERA_FLAG(two_sided)};
}
SphereOf<LaneMath> sphere(const LightGather &light) {
  return {TESSERA_FIELD3(p0), TESSERA_FIELD(radius), TESSERA_FLAG(delta)};
}
DiskOf<LaneMath> disk(const LightGather &light) {
  return {TESSERA_FIELD3(p0), TESSERA_FIELD3(u), TESSERA_FIELD3(v), TESSERA_FIELD3(n), TESSERA_FIELD(area)};
}

CylinderOf<LaneMath> cylinder(const LightGather &light) {
  return {TESSERA_FIELD3(p0), TESSERA_FIELD3(u), TESSERA_FIELD3(v), TESSERA_FIELD3(n), TESSERA_FIELD(radius),
          TESSERA_FIELD(area), TESSERA_FLAG(delta)};
}
DomeOf<LaneMath> dome(const LightInstance &l) {
  return {lanes::splat(l.u), lanes::splat(l.v), lanes::splat(l.n), lanes::splat(l.L), l.texture};
}

// s on the lanes of m, out elsewhere.
void take(LightSampleOf<LaneMath> *out, const LightSampleOf<LaneMath> &s, I m) {
  out->Li = lanes::select(m, s.Li, out->Li);
  out->wi = lanes::select(m, s.wi, out->wi);
  out->dist = lanes::select(m, s.dist, out->dist);
  out->pdf = lanes::select(m, s.pdf, out->pdf);
  out->ok = lanes::select(m, s.ok, out->ok);
  out->delta = lanes::select(m, s.delta, out->delta);
}

}  // namespace

// Not inlined (one call per 16 lanes costs nothing): profiles name light sampling's share.
__attribute__((noinline)) LightSampleOf<LaneMath> sample_lane_lights(const LightGather &light, V3 p, F ux, F uy) {
  LightSampleOf<LaneMath> out{};
  const V3 L = TESSERA_FIELD3(L);
  if (const I m = kind_mask(light, LightKind::triangle); lanes::any(m)) {
    // triangle.cpp's TriangleLight::sample.
    const EmissiveTriangle<LaneMath> t{TESSERA_FIELD3(p0), TESSERA_FIELD3(p1), TESSERA_FIELD3(p2),
                                       TESSERA_FIELD3(n),  TESSERA_FIELD3(u),  TESSERA_FIELD(area),
                                       TESSERA_FLAG(two_sided)};
    const TriangleSample<LaneMath> s = sample_emissive_triangle<LaneMath>(t, p, ux, uy, m);
    take(&out, {L, s.wi, s.dist, s.pdf, s.ok, I{}}, m);
  }
  if (const I m = kind_mask(light, LightKind::rect); lanes::any(m))
    take(&out, sample_rect_light<LaneMath>(rect(light), L, p, ux, uy, m), m);
  if (const I m = kind_mask(light, LightKind::sphere); lanes::any(m))
    take(&out, sample_sphere_light<LaneMath>(sphere(light), L, p, ux, uy, m), m);
  if (const I m = kind_mask(light, LightKind::disk); lanes::any(m))
    take(&out, sample_disk_light<LaneMath>(disk(light), L, p, ux, uy, m), m);
  if (const I m = kind_mask(light, LightKind::distant); lanes::any(m)) {
    const DistantOf<LaneMath> d{TESSERA_FIELD3(n), TESSERA_FIELD(cos_max), TESSERA_FIELD(solid_angle),
                                TESSERA_FLAG(delta)};
    take(&out, sample_distant_light<LaneMath>(d, L, ux, uy, m), m);
  }
  if (const I m = kind_mask(light, LightKind::cylinder); lanes::any(m))
    take(&out, sample_cylinder_light<LaneMath>(cylinder(light), L, p, ux, uy, m), m);
  if (const I m = kind_mask(light, LightKind::dome); lanes::any(m))
    light.for_each_light(m, [&](const LightInstance &l, I lanes_of) {
      take(&out, sample_dome_light<LaneMath>(dome(l), ux, uy, lanes_of), lanes_of);
    });
  return out;
}

V3 lane_light_radiance(const LightGather &light, V3 wi) {
  // The flat lights emit from their front (RectLight and DiskLight::radiance,
  // area_light.h's flat_radiance); the bulb wherever a ray meets it.
  const I flat = kind_mask(light, LightKind::rect) | kind_mask(light, LightKind::disk);
  const I front = TESSERA_FLAG(two_sided) | (lanes::dot(TESSERA_FIELD3(n), wi) < 0);
  return lanes::select(light.mask() & (~flat | front), TESSERA_FIELD3(L), V3{});
}

F lane_light_pdf(const LightGather &light, V3 from, V3 wi, F dist) {
  F pdf{};
  if (const I m = kind_mask(light, LightKind::rect); lanes::any(m))
    pdf = lanes::select(m, rect_light_pdf<LaneMath>(rect(light), from, wi, dist), pdf);
  if (const I m = kind_mask(light, LightKind::sphere); lanes::any(m))
    pdf = lanes::select(m, sphere_light_pdf<LaneMath>(sphere(light), from), pdf);
  if (const I m = kind_mask(light, LightKind::disk); lanes::any(m)) {
    // DiskLight::pdf: area_light.h's flat_area_pdf.
    const F cos_l = flat_light_cosine<LaneMath>(TESSERA_FIELD3(n), wi, TESSERA_FLAG(two_sided));
    pdf = lanes::select(m, area_pdf_to_solid_angle<LaneMath>(TESSERA_FIELD(area), dist, cos_l), pdf);
  }
  if (const I m = kind_mask(light, LightKind::cylinder); lanes::any(m))
    pdf = lanes::select(m, cylinder_light_pdf<LaneMath>(cylinder(light), from, wi, dist), pdf);
  return pdf;
}

V3 lane_infinite_light(const LightInstance &l, I m, V3 wi, F *pdf) {
  if (l.kind == LightKind::dome) {
    *pdf = dome_light_pdf<LaneMath>(dome(l), wi, m);
    return dome_light_radiance<LaneMath>(dome(l), wi, m);
  }
  // DistantLight::radiance and pdf: the cone's directions; none reach a delta light.
  if (l.delta) {
    *pdf = F{};
    return V3{};
  }
  const I in_cone = lanes::dot(wi, lanes::splat(l.n)) >= l.cos_max;
  *pdf = lanes::select(in_cone, lanes::splat(1 / l.solid_angle), F{});
  return lanes::select(in_cone, lanes::splat(l.L), V3{});
}

#undef TESSERA_FIELD
#undef TESSERA_FIELD3
#undef TESSERA_FLAG

}  // namespace tessera
