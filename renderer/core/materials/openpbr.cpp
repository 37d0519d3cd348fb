#include "materials/openpbr.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>

#include "materials/eon.h"
#include "materials/fresnel.h"
#include "materials/ggx_albedo.h"
#include "materials/rough_dielectric.h"
#include "materials/sheen.h"
#include "materials/thin_film.h"
#include "sampling/warp.h"

namespace tessera {

namespace {

bool same_hemisphere(Vec3 a, Vec3 b) { return a.z * b.z > 0; }
float mixf(float t, float a, float b) { return a * (1 - t) + b * t; }
Vec3 clamp01(Vec3 c) { return vmax(Vec3(0), vmin(Vec3(1), c)); }

// 16-point Gauss-Legendre nodes and weights on [0, 1] (Newton on P_16, once).
struct GaussLegendre16 {
  static constexpr int kNodes = 16;
  float x[kNodes], w[kNodes];
};
const GaussLegendre16 &gauss_legendre16() {
  static const GaussLegendre16 g = [] {
    GaussLegendre16 r{};
    constexpr int n = GaussLegendre16::kNodes;
    constexpr double pi = 3.14159265358979323846;
    for (int i = 0; i < n; ++i) {
      double t = std::cos(pi * (i + 0.75) / (n + 0.5)), dp = 1;
      for (int it = 0; it < 100; ++it) {
        double p0 = 1, p1 = t;
        for (int k = 2; k <= n; ++k) {
          const double p2 = ((2 * k - 1) * t * p1 - (k - 1) * p0) / k;
          p0 = p1, p1 = p2;
        }
        dp = n * (t * p1 - p0) / (t * t - 1);
        const double step = p1 / dp;
        t -= step;
        if (std::fabs(step) < 1e-15) break;
      }
      r.x[i] = float(0.5 * (1 - t));
      r.w[i] = float(1 / ((1 - t * t) * dp * dp));  // 2 / ((1 - t^2) P'^2), halved for [0, 1]
    }
    return r;
  }();
  return g;
}

void warn_once(std::atomic<bool> &flag, const char *what) {
  if (!flag.exchange(true)) std::fprintf(stderr, "tessera: OpenPBR %s\n", what);
}

}  // namespace

Vec3 OpenPbrSurface::emission_radiance() const {
  const float cw = tessera::clamp01(coat_weight);
  const float coat_f0 = f0_from_ior(std::max(1.0f, coat_ior));
  return emission() * lerp(cw, Vec3(1), clamp01(coat_color) * (1 - coat_f0)) * tessera::clamp01(geometry_opacity);
}

void warn_openpbr_approximations(const OpenPbrSurface &m) {
  static std::atomic<bool> subsurface{false}, film{false}, dispersion{false}, scatter{false};
  if (m.subsurface_weight > 0)
    warn_once(subsurface, "subsurface is rendered as diffuse reflection in subsurface_color (no random walk)");
  if (m.thin_film_weight > 0 && m.thin_film_thickness > 0 && m.transmission_weight > 0)
    warn_once(film, "thin_film is rendered on the opaque and metal base only (not on transmission's Fresnel)");
  if (m.transmission_weight > 0 && m.transmission_dispersion_scale > 0)
    warn_once(dispersion, "transmission dispersion is not rendered (one IOR for all wavelengths)");
  if (m.transmission_weight > 0 && (max_component(m.transmission_scatter) > 0 || m.transmission_depth > 0))
    warn_once(scatter,
              "transmission_depth/transmission_scatter: no interior medium; transmission_color tints each "
              "crossing of the surface");
}

OpenPbrBsdf::OpenPbrBsdf(const OpenPbrSurface &m, const Frame &frame, Vec3 ng, Vec3 wo_world,
                         const Frame &coat_frame, const OpenPbrConstants *constants)
    : frame_(frame), coat_frame_(coat_frame), ng_(ng), wo_world_(wo_world) {
  wo_ = frame_.to_local(wo_world);
  const float cw = tessera::clamp01(m.coat_weight);
  coat_own_frame_ = cw > 0 && (coat_frame.n.x != frame.n.x || coat_frame.n.y != frame.n.y ||
                               coat_frame.n.z != frame.n.z || coat_frame.s.x != frame.s.x ||
                               coat_frame.s.y != frame.s.y || coat_frame.s.z != frame.s.z);
  coat_wo_ = coat_own_frame_ ? coat_frame_.to_local(wo_world) : wo_;
  // The two-sided reflecting lobes are evaluated on wo's side of the base normal; the
  // coat's frame turns with it.
  if (wo_.z < 0) coat_wo_.z = -coat_wo_.z;
  const float rs = tessera::clamp01(m.specular_roughness), rc = tessera::clamp01(m.coat_roughness);
  // A coat roughens the base beneath it (the spec's coat-affected roughness).
  const float rs_coated = std::pow(std::min(1.0f, 2 * sqr(sqr(rc)) + sqr(sqr(rs))), 0.25f);
  spec_ = openpbr_ggx(mixf(cw, rs, rs_coated), m.specular_roughness_anisotropy);
  coat_ggx_ = openpbr_ggx(rc, m.coat_roughness_anisotropy);

  // The base's IOR relative to the medium above it (the coat's, where coated; inverted
  // rather than below 1, the spec's fix for total internal reflection), then its F0
  // scaled by specular_weight and turned back into an IOR.
  const float ior_s = std::max(1e-3f, m.specular_ior), ior_c = std::max(1.0f, m.coat_ior);
  float ratio = ior_s / ior_c;
  if (!(ratio > 1)) ratio = ior_c / ior_s;
  const float eta_s = mixf(cw, ior_s, ratio);
  const float f0 = std::min(0.99999f, tessera::clamp01(m.specular_weight) * f0_from_ior(eta_s));
  const float eps = (eta_s >= 1 ? 1.0f : -1.0f) * std::sqrt(f0);
  eta_ = (1 + eps) / (1 - eps);
  // An index-matched dielectric (specular_weight 0, or ior 1 against its medium) does not
  // bend light at any roughness, where Walter's half vector degenerates: its transmission
  // is then a straight pass-through (a delta lobe), its reflection nothing.
  index_matched_ = std::fabs(eta_ - 1) < 1e-3f;
  spec_f0_ = f0;
  has_specular_ = f0 > 0;
  spec_tint_ = clamp01(m.specular_color);
  trans_tint_ = clamp01(m.transmission_color);

  const float bw = tessera::clamp01(m.base_weight);
  const Vec3 bc = clamp01(m.base_color);
  const float ssw = tessera::clamp01(m.subsurface_weight);
  rho_ = clamp01(lerp(ssw, bc, clamp01(m.subsurface_color)) * bw);
  sigma_ = tessera::clamp01(m.base_diffuse_roughness);
  metal_f0_ = bc * bw;
  metal_weight_ = tessera::clamp01(m.specular_weight);
  // F82-tint (Hoffman 2019, the spec's metal): F(1/7) = Schlick(1/7) * specular_color.
  constexpr float mu_bar = 1.0f / 7.0f;
  const float k = mu_bar * std::pow(1 - mu_bar, 6.0f);
  metal_b_ = fresnel_schlick(metal_f0_, mu_bar) * (Vec3(1) - spec_tint_) / k;
  metal_ = tessera::clamp01(m.base_metalness);
  trans_ = tessera::clamp01(m.transmission_weight);

  coat_ = cw;
  coat_f0_ = f0_from_ior(ior_c);
  // Coat darkening (the spec's, as MaterialX computes it): light reflected back down by
  // the coat's underside is absorbed by the base, (1 - K) / (1 - E_base K).
  const float kcoat = 1 - (1 - coat_f0_) / sqr(ior_c);
  const Vec3 e_base = lerp(metal_, lerp(ssw, bc, clamp01(m.subsurface_color)), bc * metal_weight_);
  const Vec3 darkening = Vec3(1 - kcoat) / vmax(Vec3(1e-6f), Vec3(1) - e_base * kcoat);
  coat_tint_ = lerp(cw, Vec3(1), clamp01(m.coat_color)) *
               lerp(cw * tessera::clamp01(m.coat_darkening), Vec3(1), darkening);
  fuzz_ = tessera::clamp01(m.fuzz_weight);
  fuzz_rough_ = tessera::clamp01(m.fuzz_roughness);
  fuzz_norm_ = fuzz_ > 0 ? sheen_normalization(fuzz_rough_) : 1.0f;
  fuzz_color_ = clamp01(m.fuzz_color);
  opacity_ = tessera::clamp01(m.geometry_opacity);
  thin_ = m.geometry_thin_walled;

  if (!has_specular_) {
    diffuse_norm_ = 1;
  } else if (spec_.effectively_smooth()) {
    diffuse_norm_ = 1 / std::max(1e-4f, 1 - (spec_f0_ + (1 - spec_f0_) / 21.0f));
  } else {
    diffuse_norm_ = 1 / std::max(1e-4f, 1 - ggx_average_albedo(spec_.alpha_equivalent()).at(spec_f0_));
  }

  // Thin film: over the opaque dielectric and over the metal (compute_constants).
  film_w_ = tessera::clamp01(m.thin_film_weight);
  film_ = film_w_ > 0 && m.thin_film_thickness > 0 && ((has_specular_ && (1 - metal_) * (1 - trans_) > 0) || metal_ > 0);
  if (constants) {
    k_ = *constants;
  } else {
    compute_constants(m);
  }

  const float co = std::fabs(wo_.z);
  fuzz_o_ = fuzz_albedo(co);
  coat_o_ = coat_albedo(coat_own_frame_ ? std::max(0.0f, coat_wo_.z) : co);
  const float es = specular_albedo(co);
  diffuse_o_ = (1 - es) * diffuse_norm_;
  const float op = opacity_;
  const float under = op * (1 - fuzz_o_) * (1 - coat_o_) * luminance(coat_tint_);
  const float opaque = (1 - metal_) * (1 - trans_);
  w_[kFuzz] = op * fuzz_o_ * luminance(fuzz_color_);
  w_[kCoat] = op * (1 - fuzz_o_) * coat_o_;
  w_[kMetal] = under * metal_ * luminance(metal_albedo(co));
  if (film_) {
    const Vec3 es3 = specular_albedo_film(co);
    film_diffuse_o_ = (Vec3(1) - es3) * k_.film_diffuse_norm;
    w_[kSpecular] = under * opaque * luminance(es3 * spec_tint_);
    w_[kDiffuse] = under * opaque * luminance((Vec3(1) - es3) * rho_);
  } else {
    w_[kSpecular] = under * opaque * es * luminance(spec_tint_);
    w_[kDiffuse] = under * opaque * (1 - es) * luminance(rho_);
  }
  const float fd = fresnel_dielectric(co, thin_ && eta_ < 1 ? 1 / eta_ : eta_);
  w_[kDielectric] = under * (1 - metal_) * trans_ * (fd * luminance(spec_tint_) + (1 - fd) * luminance(trans_tint_));
  w_[kPass] = 1 - op;
  float sum = 0;
  for (float w : w_) sum += w;
  if (sum > 0) {
    for (float &w : w_) w /= sum;
  } else {
    w_[kDiffuse] = 1;  // a black surface: sample something harmless
  }
}

void OpenPbrBsdf::compute_constants(const OpenPbrSurface &m) {
  // The film beneath the coat: its ambient is the coat (blended by coat_weight as the
  // base's IOR is), the opaque dielectric's IOR made absolute against it.
  const float cw = tessera::clamp01(m.coat_weight), ior_c = std::max(1.0f, m.coat_ior);
  if (film_) {
    ThinFilm tf;
    tf.ambient_ior = mixf(cw, 1.0f, ior_c);
    tf.film_ior = m.thin_film_ior;
    tf.thickness_nm = m.thin_film_thickness * 1000;
    if (has_specular_ && (1 - metal_) * (1 - trans_) > 0)
      k_.spec_film = thin_film_dielectric_nodes(tf, eta_ * tf.ambient_ior);
    if (metal_ > 0) k_.metal_film = thin_film_f82_nodes(tf, metal_f0_, metal_b_);
    Vec3 avg(0);
    if (has_specular_) {
      avg = spec_.effectively_smooth()
                ? lerp(film_w_, Vec3(spec_f0_ + (1 - spec_f0_) / 21.0f), k_.spec_film.average())
                : lerp(film_w_, Vec3(ggx_average_albedo(spec_.alpha_equivalent()).at(spec_f0_)),
                       ggx_average_albedo(k_.spec_film, spec_.alpha_equivalent()));
    }
    k_.film_diffuse_norm = Vec3(1) / vmax(Vec3(1e-4f), Vec3(1) - avg);
  }
  // The coat's return (OpenPbrConstants::coat_return): Q and P by 16-point Gauss-Legendre
  // over the cosine, with the albedos the lobes themselves are coupled by.
  if (coat_ > 0 && (1 - metal_) * (1 - trans_) > 0) {
    // Without a film it depends on the coat's and the specular's albedo parameters alone:
    // a point whose program drives only, say, base_color reuses its thread's last value
    // for the same parameters (the same bits as computing it again).
    struct Key {
      float coat, coat_f0, coat_ax, coat_ay, spec_f0, spec_ax, spec_ay;
      bool spec;
      bool operator==(const Key &o) const {
        return coat == o.coat && coat_f0 == o.coat_f0 && coat_ax == o.coat_ax && coat_ay == o.coat_ay &&
               spec_f0 == o.spec_f0 && spec_ax == o.spec_ax && spec_ay == o.spec_ay && spec == o.spec;
      }
    };
    thread_local Key last_key{-1, 0, 0, 0, 0, 0, 0, false};
    thread_local Vec3 last_return;
    const Key key{coat_, coat_f0_, coat_ggx_.ax, coat_ggx_.ay, spec_f0_, spec_.ax, spec_.ay, has_specular_};
    if (!film_ && key == last_key) {
      k_.coat_return = last_return;
      return;
    }
    const GaussLegendre16 &gl = gauss_legendre16();
    Vec3 q(0), p(0);
    for (int k = 0; k < GaussLegendre16::kNodes; ++k) {
      const float mu = gl.x[k], w = 2 * mu * gl.w[k];
      const Vec3 ts = Vec3(1) - (film_ ? specular_albedo_film(mu) : Vec3(specular_albedo(mu)));
      const float ec = coat_albedo(mu);
      q += ts * (ec * w);
      p += ts * ((1 - ec) * w);
    }
    k_.coat_return = q / vmax(Vec3(1e-6f), p);
    if (!film_) last_key = key, last_return = k_.coat_return;
  }
}

OpenPbrConstants openpbr_constants(const OpenPbrSurface &m) {
  const Frame f{Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1)};
  return OpenPbrBsdf(m, f, Vec3(0, 0, 1), Vec3(0, 0, 1)).constants();
}

float OpenPbrBsdf::fuzz_albedo(float mu) const {
  if (fuzz_ == 0) return 0;
  return fuzz_ * std::min(1.0f, sheen_albedo(std::fabs(mu), fuzz_rough_) * fuzz_norm_);
}

float OpenPbrBsdf::coat_albedo(float mu) const {
  if (coat_ == 0) return 0;
  mu = std::fabs(mu);
  if (coat_ggx_.effectively_smooth()) return coat_ * fresnel_schlick(coat_f0_, mu);
  return coat_ * ggx_albedo(mu, coat_ggx_.alpha_equivalent()).at(coat_f0_);
}

float OpenPbrBsdf::specular_albedo(float mu) const {
  if (!has_specular_) return 0;
  mu = std::fabs(mu);
  if (spec_.effectively_smooth()) return fresnel_schlick(spec_f0_, mu);
  return ggx_albedo(mu, spec_.alpha_equivalent()).at(spec_f0_);
}

Vec3 OpenPbrBsdf::metal_f82(float mu) const {
  mu = tessera::clamp01(mu);
  return clamp01(fresnel_schlick(metal_f0_, mu) - metal_b_ * (mu * std::pow(1 - mu, 6.0f)));
}

Vec3 OpenPbrBsdf::metal_fresnel(float mu) const {
  if (film_) return lerp(film_w_, metal_f82(mu), k_.metal_film.at(mu)) * metal_weight_;
  return metal_f82(mu) * metal_weight_;
}

Vec3 OpenPbrBsdf::metal_albedo(float mu) const {
  mu = std::fabs(mu);
  const Vec3 f = metal_fresnel(mu);
  if (spec_.effectively_smooth()) return f;
  // The Schlick albedo table, scaled by how far F82 bends Schlick's curve at this angle;
  // the film's part exact from its tables.
  const Vec3 s = fresnel_schlick(metal_f0_, mu);
  const Vec3 f82 = film_ ? metal_f82(mu) * metal_weight_ : f;
  const Vec3 e = clamp01(ggx_albedo(mu, spec_.alpha_equivalent()).at(metal_f0_) * f82 / vmax(Vec3(1e-6f), s));
  if (!film_) return e;
  return lerp(film_w_, e, ggx_albedo(k_.metal_film, mu, spec_.alpha_equivalent()) * metal_weight_);
}

Vec3 OpenPbrBsdf::specular_fresnel_film(float c) const {
  return lerp(film_w_, Vec3(fresnel_schlick(spec_f0_, c)), k_.spec_film.at(c));
}

Vec3 OpenPbrBsdf::specular_albedo_film(float mu) const {
  if (!has_specular_) return Vec3(0);
  mu = std::fabs(mu);
  if (spec_.effectively_smooth()) return specular_fresnel_film(mu);
  return lerp(film_w_, Vec3(specular_albedo(mu)), ggx_albedo(k_.spec_film, mu, spec_.alpha_equivalent()));
}

float OpenPbrBsdf::top_attenuation(float a, float b) const { return (1 - fuzz_albedo(a)) * (1 - fuzz_albedo(b)); }

Vec3 OpenPbrBsdf::base_attenuation(float a, float b, float ca, float cb) const {
  return coat_tint_ * (top_attenuation(a, b) * (1 - coat_albedo(ca)) * (1 - coat_albedo(cb)));
}

bool OpenPbrBsdf::has_non_delta_lobe() const {
  return w_[kFuzz] > 0 || w_[kDiffuse] > 0 || (w_[kCoat] > 0 && !coat_ggx_.effectively_smooth()) ||
         ((w_[kMetal] > 0 || w_[kSpecular] > 0 || (w_[kDielectric] > 0 && !index_matched_)) &&
          !spec_.effectively_smooth());
}

BsdfValue OpenPbrBsdf::eval_local(Vec3 wo, Vec3 wi, Vec3 oc, Vec3 ic, float *pdf_out) const {
  BsdfValue v{};
  float pdf = 0;
  if (pdf_out) *pdf_out = 0;
  if (wo.z == 0 || wi.z == 0) return v;
  const float co = std::fabs(wo.z), ci = std::fabs(wi.z);
  const float op = opacity_;
  const bool rough = !spec_.effectively_smooth();
  const float opaque = (1 - metal_) * (1 - trans_);
  const float dielectric = index_matched_ ? 0.0f : (1 - metal_) * trans_;
  const float eta_thin = eta_ < 1 ? 1 / eta_ : eta_;

  if (same_hemisphere(wo, wi)) {
    // The reflecting lobes are two-sided: evaluated in wo's hemisphere.
    Vec3 o = wo, i = wi;
    if (o.z < 0) o.z = -o.z, i.z = -i.z;
    const Vec3 h = normalize(o + i);
    const float jac = 1 / (4 * std::max(1e-12f, dot(o, h)));
    if (fuzz_ > 0) {
      v.specular += fuzz_color_ * (op * fuzz_ * fuzz_norm_ * sheen_f_cos(sheen_r(fuzz_rough_), o, i));
      pdf += w_[kFuzz] * cosine_hemisphere_pdf(i.z);
    }
    const float top = top_attenuation(co, ci);
    // The coat's cosines, in its own frame on wo's side (the base's where it has none).
    float cco = co, cci = ci;
    if (coat_own_frame_) {
      if (wo.z < 0) ic.z = -ic.z;  // oc is already on wo's side (coat_wo_)
      cco = std::max(0.0f, oc.z), cci = std::max(0.0f, ic.z);
    }
    if (coat_ > 0 && !coat_ggx_.effectively_smooth()) {
      if (!coat_own_frame_) {
        const float f = coat_ * fresnel_schlick(coat_f0_, dot(o, h)) * coat_ggx_.D(h) * coat_ggx_.G2(o, i) / (4 * o.z);
        v.specular += Vec3(op * top * f);
        pdf += w_[kCoat] * coat_ggx_.visible_normal_pdf(o, h) * jac;
      } else if (oc.z > 0 && ic.z > 0) {
        const Vec3 hc = normalize(oc + ic);
        const float f =
            coat_ * fresnel_schlick(coat_f0_, dot(oc, hc)) * coat_ggx_.D(hc) * coat_ggx_.G2(oc, ic) / (4 * oc.z);
        v.specular += Vec3(op * top * f);
        pdf += w_[kCoat] * coat_ggx_.visible_normal_pdf(oc, hc) / (4 * std::max(1e-12f, dot(oc, hc)));
      }
    }
    const Vec3 under = base_attenuation(co, ci, cco, cci) * op;
    if (rough) {
      const float dg = spec_.D(h) * spec_.G2(o, i) / (4 * o.z);
      const float vn = spec_.visible_normal_pdf(o, h) * jac;
      if (metal_ > 0) {
        v.specular += under * metal_fresnel(dot(o, h)) * (metal_ * dg);
        pdf += w_[kMetal] * vn;
      }
      if (opaque > 0 && has_specular_) {
        if (film_) {
          v.specular += under * spec_tint_ * specular_fresnel_film(dot(o, h)) * (opaque * dg);
        } else {
          v.specular += under * spec_tint_ * (opaque * fresnel_schlick(spec_f0_, dot(o, h)) * dg);
        }
        pdf += w_[kSpecular] * vn;
      }
      if (dielectric > 0 && thin_) {
        const float F = fresnel_dielectric(dot(o, h), eta_thin);
        v.specular += under * spec_tint_ * (dielectric * F * dg);
        pdf += w_[kDielectric] * F * vn;
      }
    }
    if (opaque > 0 && !is_black(rho_)) {
      // The diffuse base receives what the specular lobe does not reflect, at both ends
      // (Kelemen-style coupling, as PreviewSurfaceBsdf); under a coat, with the light the
      // coat reflects back down returned (coat_return).
      const Vec3 under_d = coat_ > 0 ? under * (Vec3(1) + k_.coat_return) : under;
      if (film_) {
        const Vec3 t_i = Vec3(1) - specular_albedo_film(i.z);
        v.diffuse += under_d * eon_f(rho_, sigma_, o, i) * film_diffuse_o_ * t_i * (opaque * i.z);
      } else {
        const float t_i = 1 - specular_albedo(i.z);
        v.diffuse += under_d * eon_f(rho_, sigma_, o, i) * (opaque * diffuse_o_ * t_i * i.z);
      }
    }
    pdf += w_[kDiffuse] * cosine_hemisphere_pdf(i.z);
  } else if (dielectric > 0 && thin_ && rough) {
    // Thin-walled transmission: the reflection lobe mirrored through the sheet (no
    // bending), carrying 1 - F.
    const Vec3 o(wo.x, wo.y, co), r(wi.x, wi.y, ci);
    const Vec3 h = normalize(o + r);
    const float jac = 1 / (4 * std::max(1e-12f, dot(o, h)));
    const float F = fresnel_dielectric(dot(o, h), eta_thin);
    const Vec3 under = base_attenuation(co, ci, std::fabs(oc.z), std::fabs(ic.z)) * op;
    v.specular += under * trans_tint_ * (dielectric * (1 - F) * spec_.D(h) * spec_.G2(o, r) / (4 * o.z));
    pdf += w_[kDielectric] * (1 - F) * spec_.visible_normal_pdf(o, h) * jac;
  }

  if (dielectric > 0 && !thin_ && rough) {
    const RoughDielectricValue r = rough_dielectric(spec_, wo, wi, eta_);
    if (r.valid) {
      const Vec3 k = base_attenuation(co, ci, std::fabs(oc.z), std::fabs(ic.z)) * (op * dielectric);
      if (r.reflect) {
        v.specular += k * spec_tint_ * r.f;
      } else {
        v.specular += k * trans_tint_ * (r.f * ci);
      }
      pdf += w_[kDielectric] * r.pdf;
    }
  }
  if (pdf_out) *pdf_out = pdf;
  return v;
}

BsdfValue OpenPbrBsdf::eval(Vec3 wi_world, float *pdf) const {
  // Shading normals must not let light through the geometric surface (or block
  // refraction): the geometric and shading sides of wi must agree.
  const bool geo_reflect = dot(wi_world, ng_) * dot(wo_world_, ng_) > 0;
  const Vec3 wi = frame_.to_local(wi_world);
  const Vec3 ic = coat_own_frame_ ? coat_frame_.to_local(wi_world) : wi;
  BsdfValue v = eval_local(wo_, wi, coat_wo_, ic, pdf);
  if (geo_reflect != same_hemisphere(wo_, wi)) return BsdfValue{};
  return v;
}

float OpenPbrBsdf::pdf(Vec3 wi_world) const {
  float p;
  const Vec3 wi = frame_.to_local(wi_world);
  eval_local(wo_, wi, coat_wo_, coat_own_frame_ ? coat_frame_.to_local(wi_world) : wi, &p);
  return p;
}

bool OpenPbrBsdf::sample(float u_lobe, Vec2 u, BsdfSample *out) const {
  const Vec3 wo = wo_;
  if (wo.z == 0) return false;
  const float co = std::fabs(wo.z);
  const float side = wo.z < 0 ? -1.0f : 1.0f;
  const Vec3 wo_mirror(wo.x, wo.y, co);
  const float op = opacity_;
  const float dielectric = (1 - metal_) * trans_;
  int lobe = kLobes - 1;
  float acc = 0;
  for (int k = 0; k < kLobes; ++k) {
    if (u_lobe < acc + w_[k]) {
      lobe = k;
      break;
    }
    acc += w_[k];
  }
  while (lobe > 0 && w_[lobe] == 0) --lobe;  // rounding at the top end
  const float u_rest = w_[lobe] > 0 ? clamp01((u_lobe - acc) / w_[lobe]) : 0.5f;
  auto delta = [&](Vec3 wi_world, Vec3 weight) {
    out->wi = wi_world;
    out->weight_diffuse = Vec3(0);
    out->weight_specular = weight;
    out->delta = true;
    out->pdf = w_[lobe];
    return true;
  };
  const Vec3 mirror = frame_.to_world(Vec3(-wo.x, -wo.y, wo.z));
  // What the layers above pass from wo to a delta lobe's wi_world (|cos| ci to the base).
  // (A coat of its own sees wi_world at its own cosine: clamped for a reflection, as eval.)
  auto under_to = [&](Vec3 wi_world, float ci, bool reflection) {
    if (!coat_own_frame_) return base_attenuation(co, ci);
    const float cc = coat_frame_.to_local(wi_world).z * side;
    return base_attenuation(co, ci, std::max(0.0f, coat_wo_.z), reflection ? std::max(0.0f, cc) : std::fabs(cc));
  };
  Vec3 wi;
  switch (lobe) {
    case kPass:
      return delta(-wo_world_, Vec3((1 - op) / w_[kPass]));
    case kFuzz:
    case kDiffuse:
      wi = sample_cosine_hemisphere(u);
      wi.z *= side;
      break;
    case kCoat: {
      if (coat_own_frame_) return sample_own_coat(u, out);
      if (coat_ggx_.effectively_smooth())
        return delta(mirror, Vec3(op * top_attenuation(co, co) * coat_albedo(co) / w_[kCoat]));
      const Vec3 h = coat_ggx_.sample_visible_normal(wo_mirror, u);
      wi = reflect(wo_mirror, h);
      wi.z *= side;
      // A reflection below the surface is not this lobe's (its pdf counts wo's side only).
      if (!same_hemisphere(wo, wi)) return false;
      break;
    }
    case kMetal:
    case kSpecular: {
      if (spec_.effectively_smooth()) {
        const Vec3 under = under_to(mirror, co, true) * op;
        const Vec3 f = lobe == kMetal ? metal_fresnel(co) * metal_
                       : film_        ? spec_tint_ * specular_fresnel_film(co) * ((1 - metal_) * (1 - trans_))
                                      : spec_tint_ * ((1 - metal_) * (1 - trans_) * fresnel_schlick(spec_f0_, co));
        return delta(mirror, under * f / w_[lobe]);
      }
      const Vec3 h = spec_.sample_visible_normal(wo_mirror, u);
      wi = reflect(wo_mirror, h);
      wi.z *= side;
      // A reflection below the surface is not this lobe's (its pdf counts wo's side only).
      if (!same_hemisphere(wo, wi)) return false;
      break;
    }
    case kDielectric: {
      if (index_matched_)
        return delta(-wo_world_, under_to(-wo_world_, co, false) * trans_tint_ * (op * dielectric / w_[kDielectric]));
      const float eta_thin = eta_ < 1 ? 1 / eta_ : eta_;
      if (spec_.effectively_smooth()) {
        const float F = thin_ ? fresnel_dielectric(co, eta_thin) : fresnel_dielectric(wo.z, eta_);
        if (u_rest < F) {
          out->pdf = w_[kDielectric] * F;
          delta(mirror, under_to(mirror, co, true) * spec_tint_ * (op * dielectric / w_[kDielectric]));
          out->pdf = w_[kDielectric] * F;
          return true;
        }
        if (thin_) {
          delta(-wo_world_, under_to(-wo_world_, co, false) * trans_tint_ * (op * dielectric / w_[kDielectric]));
        } else {
          const Vec3 n = wo.z > 0 ? Vec3(0, 0, 1) : Vec3(0, 0, -1);
          const float etap = wo.z > 0 ? eta_ : 1 / eta_;
          Vec3 wt;
          if (!refract(wo, n, etap, &wt)) return false;
          delta(frame_.to_world(wt), under_to(frame_.to_world(wt), std::fabs(wt.z), false) * trans_tint_ *
                                         (op * dielectric / (w_[kDielectric] * sqr(etap))));
        }
        out->pdf = w_[kDielectric] * (1 - F);
        return true;
      }
      if (thin_) {
        const Vec3 wm = spec_.sample_visible_normal(wo_mirror, u);
        const float F = fresnel_dielectric(dot(wo_mirror, wm), eta_thin);
        const Vec3 r = reflect(wo_mirror, wm);
        if (r.z <= 0) return false;
        wi = Vec3(r.x, r.y, (u_rest < F ? r.z : -r.z) * side);
        break;
      }
      const Vec3 wm = spec_.sample_visible_normal(wo.z < 0 ? -wo : wo, u);
      const float F = fresnel_dielectric(dot(wo, wm), eta_);
      if (u_rest < F) {
        wi = reflect(wo, wm);
        if (!same_hemisphere(wo, wi)) return false;
      } else {
        const float c = dot(wo, wm);
        const Vec3 n = c > 0 ? wm : -wm;
        const float etap = c > 0 ? eta_ : 1 / eta_;
        if (!refract(wo, n, etap, &wi)) return false;
        if (same_hemisphere(wo, wi) || wi.z == 0) return false;
      }
      break;
    }
    default:
      return false;
  }
  if (wi.z == 0) return false;
  return weigh_by_mixture(*this, frame_.to_world(wi), out);
}

bool OpenPbrBsdf::sample_own_coat(Vec2 u, BsdfSample *out) const {
  // coat_wo_ is on wo's side of the base; `side` takes a local direction back.
  const float side = wo_.z < 0 ? -1.0f : 1.0f;
  if (!(coat_wo_.z > 0)) return false;  // wo behind the coat's normal: no coat reflection
  Vec3 ic;
  if (coat_ggx_.effectively_smooth()) {
    ic = Vec3(-coat_wo_.x, -coat_wo_.y, coat_wo_.z);
  } else {
    ic = reflect(coat_wo_, coat_ggx_.sample_visible_normal(coat_wo_, u));
    if (!(ic.z > 0)) return false;
  }
  const Vec3 wi_world = coat_frame_.to_world(Vec3(ic.x, ic.y, ic.z * side));
  const Vec3 wi = frame_.to_local(wi_world);
  if (!same_hemisphere(wo_, wi)) return false;  // below the base: not a reflection
  if (!coat_ggx_.effectively_smooth()) return weigh_by_mixture(*this, wi_world, out);
  out->wi = wi_world;
  out->weight_diffuse = Vec3(0);
  out->weight_specular =
      Vec3(opacity_ * top_attenuation(std::fabs(wo_.z), std::fabs(wi.z)) * coat_albedo(coat_wo_.z) / w_[kCoat]);
  out->delta = true;
  out->pdf = w_[kCoat];
  return true;
}

Vec3 OpenPbrBsdf::albedo() const {
  const float co = std::fabs(wo_.z);
  const float es = specular_albedo(co);
  const Vec3 es3 = film_ ? specular_albedo_film(co) : Vec3(es);
  const Vec3 opaque = film_ ? spec_tint_ * es3 + rho_ * (Vec3(1) - es3) : spec_tint_ * es + rho_ * (1 - es);
  const Vec3 base = metal_albedo(co) * metal_ + (opaque * (1 - trans_) + Vec3(trans_)) * (1 - metal_);
  const Vec3 under = coat_tint_ * ((1 - fuzz_o_) * (1 - coat_o_));
  const Vec3 surface = fuzz_color_ * fuzz_o_ + Vec3((1 - fuzz_o_) * coat_o_) + under * base;
  return surface * opacity_ + Vec3(1 - opacity_);
}

}  // namespace tessera
