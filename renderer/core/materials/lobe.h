// What a BSDF lobe is evaluated at and returns, over a math policy (math/math_policy.h):
// PreviewSurfaceBsdf's lobes for one shading point, the path stream's for its lanes. A
// lobe written as a template on these (materials/lambert.h) serves both.
#pragma once

#include "math/math_policy.h"

namespace tessera {

// A shading point as its lobes see it.
template <class M>
struct ShadingFrame {
  typename M::Frame frame;  // frame.n: the shading normal, on the front side
  typename M::V ng;         // the front geometric normal
  typename M::F wo_z;       // wo's cosine to frame.n (its local z)
  typename M::F wo_dot_ng;  // wo's cosine to ng
};

template <class M>
struct BsdfValueOf {
  typename M::V diffuse;   // f * |cos theta_i| of the diffuse lobe
  typename M::V specular;  // everything else (specular, coat, dielectric)
  typename M::V total() const { return diffuse + specular; }
  // Under a light with UsdLux diffuse and specular multipliers.
  typename M::V lit(typename M::F light_diffuse, typename M::F light_specular) const {
    return diffuse * light_diffuse + specular * light_specular;
  }
};

template <class M>
struct BsdfSampleOf {
  typename M::V wi;               // world space
  typename M::V weight_diffuse;   // f_diffuse |cos| / pdf
  typename M::V weight_specular;  // f_specular |cos| / pdf
  typename M::F pdf{};            // solid angle; meaningless when delta
  typename M::Mask delta{};
  typename M::V weight() const { return weight_diffuse + weight_specular; }
};

// The non-delta sample `wi_world` of a layered BSDF that picked one lobe to draw it but
// weighs it by the whole mixture: eval()'s f |cos| over the mixture's pdf (the one-sample
// MIS of PreviewSurfaceBsdf and OpenPbrBsdf). False where that pdf is zero.
template <class Bsdf, class Sample>
inline bool weigh_by_mixture(const Bsdf &bsdf, typename ScalarMath::V wi_world, Sample *out) {
  out->wi = wi_world;
  float pdf;
  const auto v = bsdf.eval(wi_world, &pdf);
  if (!(pdf > 0)) return false;
  out->weight_diffuse = v.diffuse / pdf;
  out->weight_specular = v.specular / pdf;
  out->pdf = pdf;
  out->delta = false;
  return true;
}

}  // namespace tessera
