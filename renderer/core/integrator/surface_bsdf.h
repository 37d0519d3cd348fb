// The BSDF at a surface hit, whichever material kind made it (materials/material_kind.h):
// PreviewSurfaceBsdf or OpenPbrBsdf behind the one interface advance_path() uses.
#pragma once

#include <variant>

#include "materials/openpbr.h"
#include "materials/preview_surface.h"

namespace tessera {

class SurfaceBsdf {
 public:
  explicit SurfaceBsdf(const PreviewSurfaceBsdf &b) : b_(b) {}
  explicit SurfaceBsdf(const OpenPbrBsdf &b) : b_(b) {}

  BsdfValue eval(Vec3 wi, float *pdf = nullptr) const {
    return std::visit([&](const auto &b) { return b.eval(wi, pdf); }, b_);
  }
  float pdf(Vec3 wi) const {
    return std::visit([&](const auto &b) { return b.pdf(wi); }, b_);
  }
  bool sample(float u_lobe, Vec2 u, BsdfSample *out) const {
    return std::visit([&](const auto &b) { return b.sample(u_lobe, u, out); }, b_);
  }
  Vec3 albedo() const {
    return std::visit([](const auto &b) { return b.albedo(); }, b_);
  }
  bool has_non_delta_lobe() const {
    return std::visit([](const auto &b) { return b.has_non_delta_lobe(); }, b_);
  }
  bool uses_lobe_sample() const {
    return std::visit([](const auto &b) { return b.uses_lobe_sample(); }, b_);
  }

 private:
  std::variant<PreviewSurfaceBsdf, OpenPbrBsdf> b_;
};

}  // namespace tessera
