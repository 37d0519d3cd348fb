// The rough dielectric interface of Walter et al. 2007 ("Microfacet Models for Refraction
// through Rough Surfaces") over any microfacet distribution with D, G2 and
// visible_normal_pdf (GGX, AnisoGGX): what UsdPreviewSurface's and OpenPBR's transmission
// lobes evaluate, written once.
#pragma once

#include <cmath>

#include "materials/fresnel.h"
#include "math/vec.h"

namespace tessera {

// f |cos wo|-free value and density of the interface between local directions wo and wi
// (either side), before the caller's lobe weight, tint and |cos wi|.
struct RoughDielectricValue {
  bool valid = false;    // false: no microfacet joins wo and wi (nothing to add)
  bool reflect = false;  // wo and wi on one side
  float f = 0;           // reflection: D G2 F / (4 |cos wo|); transmission: the BTDF / |cos wi|
  float pdf = 0;         // the density of sampling wi through the visible normals, times F or 1 - F
};

// `eta`: the inside's index over the outside's; the side of wo picks the relative index.
template <class Distribution>
inline RoughDielectricValue rough_dielectric(const Distribution &d, Vec3 wo, Vec3 wi, float eta) {
  RoughDielectricValue r;
  const float cos_o = wo.z, cos_i = wi.z;
  r.reflect = cos_o * cos_i > 0;
  float etap = 1;
  if (!r.reflect) etap = cos_o > 0 ? eta : 1 / eta;
  Vec3 wm = wi * etap + wo;  // the generalised half vector
  if (!(length_squared(wm) > 0)) return r;
  wm = normalize(wm);
  if (wm.z < 0) wm = -wm;
  if (dot(wm, wi) * cos_i < 0 || dot(wm, wo) * cos_o < 0) return r;  // a back-facing microfacet
  r.valid = true;
  const float F = fresnel_dielectric(dot(wo, wm), eta);
  const float vn = d.visible_normal_pdf(wo.z < 0 ? -wo : wo, wm);
  if (r.reflect) {
    r.f = d.D(wm) * d.G2(wo, wi) * F / (4 * std::fabs(cos_o));
    r.pdf = F * vn / (4 * std::fabs(dot(wo, wm)));
  } else {
    const float s = dot(wi, wm) + dot(wo, wm) / etap;
    const float denom = sqr(s) * cos_i * cos_o;
    r.f = d.D(wm) * (1 - F) * d.G2(wo, wi) * std::fabs(dot(wi, wm) * dot(wo, wm) / denom);
    r.f /= sqr(etap);  // radiance is compressed entering a denser medium (1 / eta^2)
    r.pdf = (1 - F) * vn * std::fabs(dot(wi, wm)) / sqr(s);
  }
  return r;
}

}  // namespace tessera
