// UsdPreviewSurface's opaque base without a coat: a rough GGX specular lobe (Schlick
// Fresnel) over a diffuse lobe that receives what the specular one does not reflect,
// written once over a math policy (math/math_policy.h). PreviewSurfaceBsdf uses it for
// every such material (preview_surface.cpp), the path stream for its lanes
// (path_stream.cpp), so both give the same bits. Its arithmetic is the general layered
// BSDF's with the coat's and the dielectric's weights at zero.
#pragma once

#include "materials/fresnel.h"
#include "materials/ggx_albedo.h"
#include "materials/lobe.h"
#include "materials/microfacet.h"
#include "sampling/warp.h"

namespace tessera {

template <class M>
inline typename M::F luminance_of(typename M::V c) {
  return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z;
}
template <class M>
inline typename M::V fresnel_schlick_of(typename M::V f0, typename M::F cos_theta) {
  using F = typename M::F;
  const F m = M::min(F{} + 1.0f, M::max(F{}, 1.0f - cos_theta));
  const F m2 = m * m;
  const F w = m2 * m2 * m;
  return {f0.x + (1.0f - f0.x) * w, f0.y + (1.0f - f0.y) * w, f0.z + (1.0f - f0.z) * w};
}

// The diffuse reflectance and the specular F0 of a UsdPreviewSurface's base from its
// inputs (`metallic` clamped to [0, 1], `ior` at least 1 + 1e-4): the specular workflow
// takes specularColor as F0; the metallic one blends F0 from the dielectric's (from ior)
// to the base colour and darkens the diffuse lobe by (1 - metallic).
template <class M>
inline void preview_base(typename M::V base_color, typename M::Mask specular_workflow, typename M::V specular_color,
                         typename M::F metallic, typename M::F ior, typename M::V *diffuse, typename M::V *f0) {
  using F = typename M::F;
  using V = typename M::V;
  const V base{M::max(F{}, M::min(F{} + 1.0f, base_color.x)), M::max(F{}, M::min(F{} + 1.0f, base_color.y)),
               M::max(F{}, M::min(F{} + 1.0f, base_color.z))};
  const V spec{M::max(F{}, M::min(F{} + 1.0f, specular_color.x)), M::max(F{}, M::min(F{} + 1.0f, specular_color.y)),
               M::max(F{}, M::min(F{} + 1.0f, specular_color.z))};
  const F r = (ior - 1.0f) / (ior + 1.0f);
  const F dielectric = r * r;
  const V metal_f0 = V{dielectric, dielectric, dielectric} * (1.0f - metallic) + base * metallic;
  *f0 = M::select(specular_workflow, spec, metal_f0);
  *diffuse = M::select(specular_workflow, base, base * (1.0f - metallic));
}

template <class M>
struct OpaqueBase {
  using F = typename M::F;
  using V = typename M::V;
  using Mask = typename M::Mask;

  ShadingFrame<M> sp;
  V wo;  // local
  V diffuse, f0;
  F alpha;
  Mask has_specular;
  V diffuse_o;  // (1 - E_spec(wo)) / (1 - E_avg): the diffuse term's wo factor
  F w_spec, w_diff;  // lobe selection probabilities at wo

  // `m`: the lanes this shading point is computed for (table look-ups read only there).
  OpaqueBase(const ShadingFrame<M> &frame, V wo_world, V diffuse_, V f0_, F alpha_, Mask m)
      : sp(frame), wo(frame.frame.to_local(wo_world)), diffuse(diffuse_), f0(f0_), alpha(alpha_) {
    has_specular = M::max_component(f0) > 0;
    const Mask spec = m & has_specular;
    const GgxAlbedoOf<M> avg = ggx_average_albedo<M>(alpha, spec);
    const V avg_f0 = avg.at(f0);
    const V norm{1.0f / M::max(F{} + 1e-4f, 1.0f - avg_f0.x), 1.0f / M::max(F{} + 1e-4f, 1.0f - avg_f0.y),
                 1.0f / M::max(F{} + 1e-4f, 1.0f - avg_f0.z)};
    const V one{F{} + 1.0f, F{} + 1.0f, F{} + 1.0f};
    const V diffuse_norm = M::select(has_specular, norm, one);
    const V es = specular_albedo(M::abs(wo.z), spec);
    diffuse_o = (one - es) * diffuse_norm;
    const F ws = luminance_of<M>(es);
    const F wd = luminance_of<M>(diffuse * (one - es));
    const F sum = ws + wd;
    // A black surface samples something harmless.
    w_spec = M::select(sum > 0, ws / sum, F{});
    w_diff = M::select(sum > 0, wd / sum, F{} + 1.0f);
  }

  V specular_albedo(F cos_theta, Mask m) const {
    return M::select(has_specular, ggx_albedo<M>(M::abs(cos_theta), alpha, m).at(f0), V{});
  }

  // f |cos theta_i| toward wi (world space) and in *pdf the density of sample() choosing it.
  BsdfValueOf<M> eval(V wi_world, F *pdf, Mask m) const {
    const V wi = sp.frame.to_local(wi_world);
    // Opaque lobes are two-sided: evaluated in the hemisphere of wo.
    const F side = M::select(wo.z < 0, F{} - 1.0f, F{} + 1.0f);
    const V o{wo.x, wo.y, wo.z * side}, i{wi.x, wi.y, wi.z * side};
    const Mask lit = (wo.z * wi.z > 0) & (wo.z != 0) & (wi.z != 0);
    V h = o + i;
    h = h / M::sqrt(M::dot(h, h));
    const F jac = 1.0f / (4.0f * M::max(F{} + 1e-12f, M::dot(o, h)));
    const V F_o = fresnel_schlick_of<M>(f0, M::dot(o, h));
    const F g = ggx_D<M>(alpha, h) * ggx_G2<M>(alpha, o, i) / (4.0f * o.z);
    const V specular = M::select(has_specular, F_o * g, V{});
    const F spec_pdf = M::select(has_specular, w_spec * ggx_visible_normal_pdf<M>(alpha, o, h) * jac, F{});
    const V one{F{} + 1.0f, F{} + 1.0f, F{} + 1.0f};
    const V t_i = one - specular_albedo(i.z, m & lit);
    const V diff = diffuse * diffuse_o * t_i * (kInvPi * i.z);
    const F diff_pdf = w_diff * (M::max(F{}, i.z) * kInvPi);
    *pdf = M::select(lit, spec_pdf + diff_pdf, F{});
    // Shading normals must not let light through the geometric surface: the geometric
    // and shading sides of wi must agree.
    const Mask geo_reflect = M::dot(wi_world, sp.ng) * sp.wo_dot_ng > 0;
    const Mask keep = lit & geo_reflect;
    return {M::select(keep, diff, V{}), M::select(keep, specular, V{})};
  }

  // A direction by the lobes' weights (u_lobe picks one), with f |cos| / pdf split by
  // lobe. Returns where a direction was found.
  Mask sample(F u_lobe, F ux, F uy, BsdfSampleOf<M> *out, Mask m) const {
    const F co = M::abs(wo.z);
    const F side = M::select(wo.z < 0, F{} - 1.0f, F{} + 1.0f);
    const V wo_mirror{wo.x, wo.y, co};
    const V h = ggx_sample_visible_normal<M>(alpha, wo_mirror, ux, uy);
    const V reflected = h * (2.0f * M::dot(wo_mirror, h)) - wo_mirror;
    const V cosine = sample_cosine_hemisphere<M>(ux, uy);
    V wi = M::select(u_lobe < w_spec, reflected, cosine);
    wi.z = wi.z * side;
    out->wi = sp.frame.to_world(wi);
    F pdf;
    const BsdfValueOf<M> v = eval(out->wi, &pdf, m);
    out->weight_diffuse = v.diffuse / pdf;
    out->weight_specular = v.specular / pdf;
    out->pdf = pdf;
    out->delta = Mask{};
    return (wo.z != 0) & (wi.z != 0) & (pdf > 0);
  }

  // Directional albedo at wo (the albedo AOV).
  V albedo(Mask m) const {
    const V es = specular_albedo(M::abs(wo.z), m);
    const V one{F{} + 1.0f, F{} + 1.0f, F{} + 1.0f};
    return diffuse * (one - es) + es;
  }
};

}  // namespace tessera
