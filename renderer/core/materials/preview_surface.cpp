#include "materials/preview_surface.h"

#include <algorithm>

#include "materials/lambert.h"
#include "materials/rough_dielectric.h"
#include "sampling/warp.h"

namespace tessera {

namespace {
bool same_hemisphere(Vec3 a, Vec3 b) { return a.z * b.z > 0; }

}  // namespace

bool is_plain_lambert(const PreviewSurface &m) {
  return m.use_specular_workflow && max_component(m.specular_color) <= 0 && m.clearcoat <= 0 &&
         (m.is_cutout() || m.opacity >= 1);
}

bool is_opaque_base(const PreviewSurface &m) {
  const float transmission = m.is_cutout() ? 0.0f : (1 - clamp01(m.opacity)) * (m.use_specular_workflow ? 1.0f : 1 - clamp01(m.metallic));
  return clamp01(m.clearcoat) == 0 && transmission == 0 &&
         !GGX{roughness_to_alpha(m.roughness)}.effectively_smooth();
}

PreviewSurfaceBsdf::PreviewSurfaceBsdf(const PreviewSurface &m, Vec3 base_color, const Frame &frame,
                                       Vec3 ng, Vec3 wo_world)
    : frame_(frame), ng_(ng) {
  wo_ = frame_.to_local(wo_world);
  wo_world_ = wo_world;
  Vec3 base = vmax(Vec3(0), vmin(Vec3(1), base_color));
  if (is_plain_lambert(m)) {
    // What the general code below computes for a plain Lambertian, without computing it.
    lambert_only_ = true;
    diffuse_ = base;
    spec_f0_ = Vec3(0);
    spec_ = coat_ggx_ = GGX{1};
    coat_ = coat_f0_ = transmission_ = 0;
    ior_ = 1.5f;
    has_specular_ = false;
    diffuse_norm_ = diffuse_o_ = Vec3(1);
    w_coat_ = w_spec_ = w_trans_ = 0;
    w_diff_ = 1;
    return;
  }
  spec_ = GGX{roughness_to_alpha(m.roughness)};
  coat_ggx_ = GGX{roughness_to_alpha(m.clearcoat_roughness)};
  const float ior = std::max(1.0f + 1e-4f, m.ior);
  ior_ = ior;
  const float metallic = clamp01(m.metallic);
  // Specular workflow: specularColor is F0 (normal incidence), metallic is ignored.
  // Metallic workflow: F0 blends from the dielectric value (from ior) to the base colour.
  preview_base<ScalarMath>(base_color, m.use_specular_workflow, m.specular_color, metallic, ior, &diffuse_, &spec_f0_);
  if (m.use_specular_workflow) {
    transmission_ = m.is_cutout() ? 0.0f : 1 - clamp01(m.opacity);
  } else {
    transmission_ = m.is_cutout() ? 0.0f : (1 - clamp01(m.opacity)) * (1 - metallic);
  }
  coat_ = clamp01(m.clearcoat);
  coat_f0_ = f0_from_ior(ior);
  has_specular_ = max_component(spec_f0_) > 0;
  if (!has_specular_) {
    diffuse_norm_ = Vec3(1);
  } else if (spec_.effectively_smooth()) {
    // A mirror's albedo is Schlick's F; its cosine-weighted average is F0 + (1 - F0)/21.
    diffuse_norm_ = Vec3(1) / vmax(Vec3(1e-4f), Vec3(1) - (spec_f0_ + (Vec3(1) - spec_f0_) / 21.0f));
  } else {
    diffuse_norm_ = Vec3(1) / vmax(Vec3(1e-4f), Vec3(1) - ggx_average_albedo(spec_.alpha).at(spec_f0_));
  }

  if (coat_ == 0 && transmission_ == 0 && (!has_specular_ || !spec_.effectively_smooth())) {
    opaque_.emplace(shading_frame(), wo_world_, diffuse_, spec_f0_, spec_.alpha, true);
    w_coat_ = w_trans_ = 0;
    w_spec_ = opaque_->w_spec;
    w_diff_ = opaque_->w_diff;
    return;
  }
  const float co = std::fabs(wo_.z);
  const float fc = coat_albedo(co);
  const float base_w = 1 - fc;
  const Vec3 es = specular_albedo(co);
  coat_albedo_o_ = fc;
  diffuse_o_ = (Vec3(1) - es) * diffuse_norm_;
  w_coat_ = fc;
  w_spec_ = base_w * (1 - transmission_) * luminance(es);
  w_diff_ = base_w * (1 - transmission_) * luminance(diffuse_ * (Vec3(1) - es));
  w_trans_ = base_w * transmission_;
  float sum = w_coat_ + w_spec_ + w_diff_ + w_trans_;
  if (sum > 0) {
    w_coat_ /= sum, w_spec_ /= sum, w_diff_ /= sum, w_trans_ /= sum;
  } else {
    w_diff_ = 1;  // a black surface: sample something harmless
  }
}

float PreviewSurfaceBsdf::coat_albedo(float cos_theta) const {
  if (coat_ == 0) return 0;
  const float mu = std::fabs(cos_theta);
  if (coat_ggx_.effectively_smooth()) return coat_ * fresnel_schlick(coat_f0_, mu);
  return coat_ * ggx_albedo(mu, coat_ggx_.alpha).at(coat_f0_);
}

Vec3 PreviewSurfaceBsdf::specular_albedo(float cos_theta) const {
  if (!has_specular_) return Vec3(0);
  const float mu = std::fabs(cos_theta);
  if (spec_.effectively_smooth()) return fresnel_schlick(spec_f0_, mu);
  return ggx_albedo(mu, spec_.alpha).at(spec_f0_);
}

bool PreviewSurfaceBsdf::has_non_delta_lobe() const {
  return (w_diff_ > 0) || (w_coat_ > 0 && !coat_ggx_.effectively_smooth()) ||
         ((w_spec_ > 0 || w_trans_ > 0) && !spec_.effectively_smooth());
}

BsdfValue PreviewSurfaceBsdf::eval_local(Vec3 wo, Vec3 wi, float *pdf_out) const {
  // Values and the sampling density share their half vectors, so they are computed
  // together: NEE and sampling need both for MIS.
  BsdfValue v{};
  float pdf = 0;
  if (pdf_out) *pdf_out = 0;
  if (wo.z == 0 || wi.z == 0) return v;
  const float ci_abs = std::fabs(wi.z);
  // The coat attenuates everything beneath it, on the way in and on the way out.
  const float atten = (1 - coat_albedo_o_) * (1 - coat_albedo(ci_abs));

  if (same_hemisphere(wo, wi)) {
    // Opaque lobes are two-sided: evaluate in the hemisphere of wo.
    Vec3 o = wo, i = wi;
    if (o.z < 0) o.z = -o.z, i.z = -i.z;
    // The half vector only matters to glossy lobes; a pure Lambertian skips it.
    const bool glossy = (coat_ > 0 && !coat_ggx_.effectively_smooth()) ||
                        (has_specular_ && transmission_ < 1 && !spec_.effectively_smooth());
    const Vec3 h = glossy ? normalize(o + i) : Vec3(0, 0, 1);
    const float jac = glossy ? 1 / (4 * std::max(1e-12f, dot(o, h))) : 0.0f;
    if (coat_ > 0 && !coat_ggx_.effectively_smooth()) {
      float f = coat_ * fresnel_schlick(coat_f0_, dot(o, h)) * coat_ggx_.D(h) *
                coat_ggx_.G2(o, i) / (4 * o.z);  // x cos(theta_i) / (4 cos_o cos_i)
      v.specular += Vec3(f);
      pdf += w_coat_ * coat_ggx_.visible_normal_pdf(o, h) * jac;
    }
    const float opaque = 1 - transmission_;
    if (opaque > 0 && has_specular_ && !spec_.effectively_smooth()) {
      Vec3 F = fresnel_schlick(spec_f0_, dot(o, h));
      v.specular += F * (atten * opaque * spec_.D(h) * spec_.G2(o, i) / (4 * o.z));
      pdf += w_spec_ * spec_.visible_normal_pdf(o, h) * jac;
    }
    if (opaque > 0 && !is_black(diffuse_)) {
      // Lambert receives exactly what the specular lobe does not reflect, at both ends;
      // dividing by 1 - E_avg makes it reciprocal and energy-conserving.
      Vec3 t_i = Vec3(1) - specular_albedo(i.z);
      v.diffuse += diffuse_ * diffuse_o_ * t_i * (atten * opaque * kInvPi * i.z);
    }
    if (w_diff_ > 0) pdf += w_diff_ * cosine_hemisphere_pdf(i.z);
  }

  if (transmission_ > 0 && !spec_.effectively_smooth()) {
    const RoughDielectricValue r = rough_dielectric(spec_, wo, wi, ior_);
    if (r.valid) {
      const float k = atten * transmission_;
      v.specular += Vec3(r.reflect ? k * r.f : k * r.f * ci_abs);
      pdf += w_trans_ * r.pdf;
    }
  }
  if (pdf_out) *pdf_out = pdf;
  return v;
}

BsdfValue PreviewSurfaceBsdf::eval(Vec3 wi_world, float *pdf) const {
  if (opaque_) {
    float p;
    const BsdfValue v = opaque_->eval(wi_world, &p, true);
    if (pdf) *pdf = p;
    return v;
  }
  if (lambert_only_) {
    // eval_local's opaque branch with every layering factor equal to one.
    float p;
    const BsdfValue v = lambert_eval<ScalarMath>(shading_frame(), diffuse_, wi_world, &p);
    if (pdf) *pdf = p;
    return v;
  }
  // Shading normals must not let light through the geometric surface (or block
  // refraction): the geometric and shading sides of wi must agree.
  const bool geo_reflect = dot(wi_world, ng_) * dot(wo_world_, ng_) > 0;
  Vec3 wi = frame_.to_local(wi_world);
  BsdfValue v = eval_local(wo_, wi, pdf);
  if (geo_reflect != same_hemisphere(wo_, wi)) return BsdfValue{};
  return v;
}

float PreviewSurfaceBsdf::pdf(Vec3 wi_world) const {
  float p;
  if (opaque_) {
    opaque_->eval(wi_world, &p, true);
    return p;
  }
  eval_local(wo_, frame_.to_local(wi_world), &p);
  return p;
}

bool PreviewSurfaceBsdf::sample(float u_lobe, Vec2 u, BsdfSample *out) const {
  // Cosine sampling is exact for a Lambertian: f |cos| / pdf is the reflectance.
  if (lambert_only_) return lambert_sample<ScalarMath>(shading_frame(), diffuse_, u.x, u.y, out);
  if (opaque_) return opaque_->sample(u_lobe, u.x, u.y, out, true);
  const Vec3 wo = wo_;
  if (wo.z == 0) return false;
  const float co = std::fabs(wo.z);
  // Opaque lobes mirror wo across the tangent plane (two-sided); the dielectric flips it.
  const Vec3 wo_mirror(wo.x, wo.y, co);
  const Vec3 wo_up = wo.z < 0 ? -wo : wo;
  const float side = wo.z < 0 ? -1.0f : 1.0f;
  Vec3 wi;
  // Pick a lobe by its estimated reflectance at wo; reuse the remainder of u_lobe.
  if (u_lobe < w_coat_) {
    if (coat_ggx_.effectively_smooth()) {
      out->wi = frame_.to_world(Vec3(-wo.x, -wo.y, wo.z));
      out->weight_diffuse = Vec3(0);
      out->weight_specular = Vec3(coat_albedo(co) / w_coat_);
      out->delta = true;
      out->pdf = w_coat_;
      return true;
    }
    Vec3 h = coat_ggx_.sample_visible_normal(wo_mirror, u);
    wi = reflect(wo_mirror, h);
    wi.z *= side;
    // A reflection lobe's direction under the surface is not one of its samples: pdf()
    // there counts only the dielectric's transmission, so keeping it would over-weight it.
    if (!same_hemisphere(wo, wi)) return false;
  } else if (u_lobe < w_coat_ + w_spec_) {
    if (spec_.effectively_smooth()) {
      const float atten = sqr(1 - coat_albedo(co));
      Vec3 F = fresnel_schlick(spec_f0_, co);
      out->wi = frame_.to_world(Vec3(-wo.x, -wo.y, wo.z));
      out->weight_diffuse = Vec3(0);
      out->weight_specular = F * (atten * (1 - transmission_) / w_spec_);
      out->delta = true;
      out->pdf = w_spec_;
      return true;
    }
    Vec3 h = spec_.sample_visible_normal(wo_mirror, u);
    wi = reflect(wo_mirror, h);
    wi.z *= side;
    if (!same_hemisphere(wo, wi)) return false;  // as the coat's, above
  } else if (u_lobe < w_coat_ + w_spec_ + w_diff_) {
    wi = sample_cosine_hemisphere(u);
    wi.z *= side;
  } else {
    // Dielectric: choose reflection or refraction by Fresnel at the sampled microfacet.
    float u_rest = w_trans_ > 0 ? (u_lobe - (1 - w_trans_)) / w_trans_ : 0.5f;
    u_rest = clamp01(u_rest);
    if (spec_.effectively_smooth()) {
      const float F = fresnel_dielectric(wo.z, ior_);
      const float atten = sqr(1 - coat_albedo(co));
      out->weight_diffuse = Vec3(0);
      out->delta = true;
      if (u_rest < F) {
        out->wi = frame_.to_world(Vec3(-wo.x, -wo.y, wo.z));
        out->weight_specular = Vec3(atten * transmission_ / w_trans_);
        out->pdf = w_trans_ * F;
      } else {
        Vec3 n = wo.z > 0 ? Vec3(0, 0, 1) : Vec3(0, 0, -1);
        float etap = wo.z > 0 ? ior_ : 1 / ior_;
        Vec3 wt;
        if (!refract(wo, n, etap, &wt)) return false;
        out->wi = frame_.to_world(wt);
        out->weight_specular = Vec3(atten * transmission_ / (w_trans_ * sqr(etap)));
        out->pdf = w_trans_ * (1 - F);
      }
      return true;
    }
    Vec3 wm = spec_.sample_visible_normal(wo_up, u);
    const float F = fresnel_dielectric(dot(wo, wm), ior_);
    if (u_rest < F) {
      wi = reflect(wo, wm);
      if (!same_hemisphere(wo, wi)) return false;
    } else {
      float c = dot(wo, wm);
      Vec3 n = c > 0 ? wm : -wm;
      float etap = c > 0 ? ior_ : 1 / ior_;
      if (!refract(wo, n, etap, &wi)) return false;
      if (same_hemisphere(wo, wi) || wi.z == 0) return false;
    }
  }
  if (wi.z == 0) return false;
  return weigh_by_mixture(*this, frame_.to_world(wi), out);
}

Vec3 PreviewSurfaceBsdf::albedo() const {
  if (opaque_) return opaque_->albedo(true);
  const float co = std::fabs(wo_.z);
  const float fc = coat_albedo(co);
  Vec3 es = specular_albedo(co);
  Vec3 opaque = diffuse_ * (Vec3(1) - es) + es;
  return Vec3(fc) + (opaque * (1 - transmission_) + Vec3(transmission_)) * (1 - fc);
}

}  // namespace tessera
