// UsdPreviewSurface as a layered BSDF: an optional clearcoat over a base that mixes an
// opaque part (GGX specular over a diffuse lobe, Schlick Fresnel as the spec prescribes)
// with a dielectric part for opacity < 1 (rough or smooth refraction with exact Fresnel).
// See docs/usd-support.md for the mapping of every input.
#pragma once

#include <cstdint>
#include <optional>

#include "materials/fresnel.h"
#include "materials/ggx_albedo.h"
#include "materials/lobe.h"
#include "materials/microfacet.h"
#include "materials/opaque_base.h"
#include "math/vec.h"

namespace tessera {

// The authored inputs, as constants (UsdPreviewSurface spec names and fallbacks).
struct PreviewSurface {
  Vec3 diffuse_color{0.18f, 0.18f, 0.18f};
  Vec3 emissive_color{0, 0, 0};
  bool use_specular_workflow = false;
  Vec3 specular_color{0, 0, 0};
  float metallic = 0;
  float roughness = 0.5f;
  float clearcoat = 0;
  float clearcoat_roughness = 0.01f;
  float opacity = 1;
  float opacity_threshold = 0;
  float ior = 1.5f;
  Vec3 normal{0, 0, 1};
  bool use_vertex_color = false;  // diffuse_color comes from the mesh's displayColor

  bool is_emissive() const { return !is_black(emissive_color); }
  // opacityThreshold > 0 turns opacity into a binary cutout (the spec's "masking").
  bool is_cutout() const { return opacity_threshold > 0; }
};

// No coat, no specular lobe (a black specularColor: the metallic workflow always has one,
// from ior), opaque: nothing but Lambert, whatever the base colour.
bool is_plain_lambert(const PreviewSurface &m);

using BsdfValue = BsdfValueOf<ScalarMath>;
using BsdfSample = BsdfSampleOf<ScalarMath>;

// A PreviewSurface evaluated at one shading point.
class PreviewSurfaceBsdf {
 public:
  // `base_color` is the diffuse colour after displayColor substitution; `frame.n` is the
  // shading normal on the front side; `ng` is the front geometric normal.
  PreviewSurfaceBsdf(const PreviewSurface &m, Vec3 base_color, const Frame &frame, Vec3 ng,
                     Vec3 wo_world);

  // f |cos theta_i|; with `pdf`, also the density of sample() choosing wi.
  BsdfValue eval(Vec3 wi_world, float *pdf = nullptr) const;
  float pdf(Vec3 wi_world) const;
  bool sample(float u_lobe, Vec2 u, BsdfSample *out) const;
  // Directional albedo estimate at wo (for the albedo AOV and denoisers).
  Vec3 albedo() const;
  bool has_non_delta_lobe() const;
  // Whether sample() reads u_lobe (a lone Lambert lobe has nothing to choose).
  bool uses_lobe_sample() const { return !lambert_only_; }

 private:
  // Local-frame value and sampling density of the non-delta lobes.
  BsdfValue eval_local(Vec3 wo, Vec3 wi, float *pdf) const;
  // Energy the coat reflects at |cos theta| (its directional albedo, times its weight).
  float coat_albedo(float cos_theta) const;
  // Directional albedo of the base's specular lobe, per channel.
  Vec3 specular_albedo(float cos_theta) const;
  // The shading point as the Lambert lobe (materials/lambert.h) sees it.
  ShadingFrame<ScalarMath> shading_frame() const { return {frame_, ng_, wo_.z, dot(wo_world_, ng_)}; }

  Frame frame_;
  Vec3 ng_;
  Vec3 wo_;        // local
  Vec3 wo_world_;
  float coat_albedo_o_ = 0;  // coat albedo at wo
  Vec3 diffuse_o_;           // (1 - E_spec(wo)) / (1 - E_avg): the diffuse term's wo factor
  Vec3 diffuse_;   // diffuse reflectance (already zero for metals)
  Vec3 spec_f0_;
  GGX spec_, coat_ggx_;
  float coat_, coat_f0_;
  float transmission_;  // weight of the dielectric part of the base
  float ior_;
  Vec3 diffuse_norm_;
  // F0 of exactly zero (black specularColor, or ior 1) means no specular lobe at all:
  // Schlick's grazing term for an index-matched interface is an artefact.
  bool has_specular_ = true;  // 1 / (1 - average specular albedo), per channel
  // Lobe selection probabilities at wo: coat, specular, diffuse, dielectric.
  float w_coat_, w_spec_, w_diff_, w_trans_;
  // Nothing but the Lambert lobe (no coat, no specular, opaque): eval and sample take a
  // short path that skips the layering arithmetic, which is all zeros then.
  bool lambert_only_ = false;
  // No coat, opaque, a rough specular lobe or none: the lobes of materials/opaque_base.h,
  // which the path stream's lanes compute with the same arithmetic.
  std::optional<OpaqueBase<ScalarMath>> opaque_;
};

// Whether a material's base is all of it: opaque (or a cut-out), no coat, and a specular
// lobe that is rough (not a delta lobe) or absent (materials/opaque_base.h).
bool is_opaque_base(const PreviewSurface &m);

}  // namespace tessera
