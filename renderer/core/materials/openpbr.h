// OpenPBR Surface (1.1) as a layered BSDF, following the specification's structure as
// MaterialX's open_pbr_surface graph builds it: fuzz over coat over a base that mixes
// metal (F82-tint Fresnel), an opaque dielectric (GGX specular over energy-preserving
// Oren-Nayar diffuse; subsurface rendered as that diffuse in subsurface_color) and a
// transmissive dielectric (rough or smooth, solid or thin-walled), all of it scaled by
// geometry_opacity with the rest passing straight through. Layers are coupled by
// directional albedo scaling, (1 - E(wo)) (1 - E(wi)) on each side, which is reciprocal and
// never gains energy; the light the coat reflects back down onto the diffuse base is
// returned by a reciprocal term of the same shape (OpenPbrConstants::coat_return).
// docs/materials.md lists every parameter and the approximations.
#pragma once

#include "materials/ggx_aniso.h"
#include "materials/lobe.h"
#include "materials/piecewise_fresnel.h"
#include "materials/preview_surface.h"
#include "math/vec.h"

namespace tessera {

// The parameters, as constants: the OpenPBR 1.1 names and defaults (MaterialX's
// ND_open_pbr_surface_surfaceshader).
struct OpenPbrSurface {
  float base_weight = 1;
  Vec3 base_color{0.8f, 0.8f, 0.8f};
  float base_diffuse_roughness = 0;
  float base_metalness = 0;
  float specular_weight = 1;
  Vec3 specular_color{1, 1, 1};
  float specular_roughness = 0.3f;
  float specular_roughness_anisotropy = 0;
  float specular_ior = 1.5f;
  float transmission_weight = 0;
  Vec3 transmission_color{1, 1, 1};
  float transmission_depth = 0;
  Vec3 transmission_scatter{0, 0, 0};
  float transmission_scatter_anisotropy = 0;
  float transmission_dispersion_scale = 0;
  float transmission_dispersion_abbe_number = 20;
  float subsurface_weight = 0;
  Vec3 subsurface_color{0.8f, 0.8f, 0.8f};
  float subsurface_radius = 1;
  Vec3 subsurface_radius_scale{1, 0.5f, 0.25f};
  float subsurface_scatter_anisotropy = 0;
  float fuzz_weight = 0;
  Vec3 fuzz_color{1, 1, 1};
  float fuzz_roughness = 0.5f;
  float coat_weight = 0;
  Vec3 coat_color{1, 1, 1};
  float coat_roughness = 0;
  float coat_roughness_anisotropy = 0;
  float coat_ior = 1.6f;
  float coat_darkening = 1;
  float thin_film_weight = 0;
  float thin_film_thickness = 0.5f;  // micrometres
  float thin_film_ior = 1.4f;
  float emission_luminance = 0;  // nits: emitted radiance = emission_luminance * emission_color
  Vec3 emission_color{1, 1, 1};
  float geometry_opacity = 1;
  bool geometry_thin_walled = false;
  // geometry_normal, geometry_coat_normal and geometry_tangent as tangent-space vectors
  // (normal maps; (0,0,1) and (1,0,0) are no map). The tangent orients the anisotropy.
  Vec3 normal{0, 0, 1};
  Vec3 coat_normal{0, 0, 1};
  Vec3 tangent{1, 0, 0};

  // The emitted radiance (before the coat and opacity; emission_radiance() has them).
  Vec3 emission() const { return emission_color * emission_luminance; }
  // What the surface emits towards any direction: emission through the coat (tinted by
  // coat_color and its F0, MaterialX's coated EDF without its angular falloff), times
  // geometry_opacity. Uniform, so light sampling and hits agree.
  Vec3 emission_radiance() const;
  bool is_emissive() const { return !is_black(emission()) && geometry_opacity > 0; }
};

// Prints, once per process and kind, what an OpenPBR material asks for that the core
// approximates (subsurface as diffuse, thin film, dispersion, transmission scattering).
void warn_openpbr_approximations(const OpenPbrSurface &m);

// What an OpenPbrBsdf derives from the material alone, not from the shading point: the
// thin film's Fresnel at its 16 cosines (and the diffuse normalisation under them) and the
// coat's return of interreflected light. Scene::add_material computes it once for a
// material whose program drives none of the inputs it reads (ShadingProgram::
// binds_openpbr_layers); an OpenPbrBsdf given none computes it itself, with the same code
// and so the same bits.
struct OpenPbrConstants {
  PiecewiseFresnel spec_film, metal_film;  // the film on the opaque dielectric and the metal
  Vec3 film_diffuse_norm{1, 1, 1};         // 1 / (1 - average filmed specular albedo)
  // The diffuse base's coupled lobe is scaled by 1 + coat_return: Q / P per channel, with
  // Q = 2 int (1 - E_s) E_c mu dmu (what the coat reflects back down of the diffuse light
  // it would pass) and P = 2 int (1 - E_s) (1 - E_c) mu dmu (what it passes): the
  // returned light leaves as the first pass does. 0 without a coat.
  Vec3 coat_return{0, 0, 0};
};
OpenPbrConstants openpbr_constants(const OpenPbrSurface &m);

// An OpenPbrSurface evaluated at one shading point; PreviewSurfaceBsdf's interface.
class OpenPbrBsdf {
 public:
  // frame.s is the tangent (anisotropy's x axis), frame.n the shading normal on the
  // front side; ng the front geometric normal. coat_frame: the coat's (coat_normal's)
  // frame, on the front side too; the base's where omitted. `constants`:
  // openpbr_constants(m) computed beforehand, or null to compute them here.
  OpenPbrBsdf(const OpenPbrSurface &m, const Frame &frame, Vec3 ng, Vec3 wo_world,
              const OpenPbrConstants *constants = nullptr)
      : OpenPbrBsdf(m, frame, ng, wo_world, frame, constants) {}
  OpenPbrBsdf(const OpenPbrSurface &m, const Frame &frame, Vec3 ng, Vec3 wo_world, const Frame &coat_frame,
              const OpenPbrConstants *constants = nullptr);
  const OpenPbrConstants &constants() const { return k_; }

  BsdfValue eval(Vec3 wi_world, float *pdf = nullptr) const;
  float pdf(Vec3 wi_world) const;
  bool sample(float u_lobe, Vec2 u, BsdfSample *out) const;
  Vec3 albedo() const;
  bool has_non_delta_lobe() const;
  bool uses_lobe_sample() const { return true; }

 private:
  enum Lobe { kFuzz, kCoat, kMetal, kSpecular, kDiffuse, kDielectric, kPass, kLobes };
  // wo and wi in the base's frame; oc and ic in the coat's (equal to them unless the coat
  // has its own normal).
  BsdfValue eval_local(Vec3 wo, Vec3 wi, Vec3 oc, Vec3 ic, float *pdf) const;
  bool sample_own_coat(Vec2 u, BsdfSample *out) const;  // the coat lobe, in its own frame
  float fuzz_albedo(float mu) const;   // fuzz_weight * E_fuzz
  float coat_albedo(float mu) const;   // coat_weight * E_coat
  float specular_albedo(float mu) const;  // the opaque dielectric's GGX, untinted
  Vec3 metal_albedo(float mu) const;
  Vec3 metal_fresnel(float mu) const;    // F82-tint (and thin film), times specular_weight
  Vec3 metal_f82(float mu) const;        // F82-tint alone, before specular_weight
  // The opaque dielectric's Fresnel and directional albedo with its thin film (untinted).
  Vec3 specular_fresnel_film(float c) const;
  Vec3 specular_albedo_film(float mu) const;
  // What the layers above the base pass at base |cos| a and b and coat cosines ca and cb
  // (fuzz, coat, its tint).
  Vec3 base_attenuation(float a, float b) const { return base_attenuation(a, b, a, b); }
  Vec3 base_attenuation(float a, float b, float ca, float cb) const;
  float top_attenuation(float a, float b) const;  // the fuzz layer's part of it
  void compute_constants(const OpenPbrSurface &m);  // k_, from the derived values before it

  Frame frame_, coat_frame_;
  bool coat_own_frame_ = false;  // coat_normal differs from normal (and the coat is on)
  Vec3 ng_, wo_, wo_world_;
  Vec3 coat_wo_;                 // wo in the coat's frame
  AnisoGGX spec_, coat_ggx_;
  Vec3 rho_;           // diffuse albedo
  float sigma_;        // EON roughness
  float spec_f0_;      // opaque dielectric specular F0 (Schlick), after specular_weight
  Vec3 spec_tint_;     // specular_color
  bool has_specular_;
  float eta_;          // the dielectric's relative IOR (after the coat and specular_weight)
  bool index_matched_; // eta_ within 1e-3 of 1: transmission passes straight through
  Vec3 trans_tint_;
  Vec3 metal_f0_, metal_b_;  // F82: F = Schlick(F0) - b mu (1 - mu)^6
  float metal_weight_;       // specular_weight
  float metal_, trans_;      // base_metalness, transmission_weight
  float coat_, coat_f0_;
  Vec3 coat_tint_;           // coat_color and coat darkening, mixed by coat_weight
  float fuzz_, fuzz_rough_, fuzz_norm_ = 1;
  Vec3 fuzz_color_;
  float opacity_;
  bool thin_;
  float diffuse_norm_;  // 1 / (1 - average specular albedo)
  float diffuse_o_;     // (1 - E_spec(wo)) * diffuse_norm_
  float fuzz_o_ = 0, coat_o_ = 0;  // fuzz and coat albedo at wo
  float w_[kLobes] = {};           // lobe selection probabilities at wo
  // Thin film (materials/thin_film.h) on the opaque dielectric's and the metal's
  // Fresnel, mixed in by thin_film_weight; the diffuse coupling then per channel.
  bool film_ = false;
  float film_w_ = 0;
  Vec3 film_diffuse_o_;
  OpenPbrConstants k_;  // the film's nodes and norm, the coat's return
};

}  // namespace tessera
