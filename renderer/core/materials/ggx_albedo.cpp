#include "materials/ggx_albedo.h"

#include <algorithm>
#include <array>

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "materials/fresnel.h"
#include "materials/microfacet.h"
#include "sampling/sobol.h"

namespace tessera {

namespace {

constexpr int kMu = GgxAlbedoTables::kMu, kRough = GgxAlbedoTables::kRough, kSamples = 1024;

struct Tables {
  std::array<float, kMu * kRough> scale{}, bias{};
  std::array<float, kRough> avg_scale{}, avg_bias{};

  // One row per roughness, rows in parallel: each row's sums are what one thread
  // computes, so the tables are the same on any number of threads. The whole build is
  // about a million VNDF samples (measured: 26 ms on one core), paid by a process's first
  // specular shading point, inside a render: isolated, the waiting thread cannot pick up
  // an outer task (a tile) that would wait on this same initialisation.
  Tables() {
    tbb::this_task_arena::isolate([this] {
      tbb::parallel_for(0, kRough, [this](int r) { build_row(r); });
    });
  }

  void build_row(int r) {
    const float roughness = float(r) / (kRough - 1);
    const GGX ggx{roughness_to_alpha(roughness)};
    double avg_s = 0, avg_b = 0;
    for (int m = 0; m < kMu; ++m) {
      // Cell-centred in mu so grazing angles never divide by zero.
      const float mu = (m + 0.5f) / kMu;
      const Vec3 wo(safe_sqrt(1 - mu * mu), 0, mu);
      double s = 0, b = 0;
      for (int i = 0; i < kSamples; ++i) {
        // A fixed (0,2)-sequence: the tables are identical on every machine and run.
        Vec2 u{to_unit_float(sobol_dimension0(uint32_t(i))), to_unit_float(sobol_dimension1(uint32_t(i)))};
        Vec3 h = ggx.sample_visible_normal(wo, u);
        Vec3 wi = reflect(wo, h);
        if (wi.z <= 0) continue;
        // f cos / pdf for VNDF sampling is F * G2 / G1(wo).
        const float g = ggx.G2(wo, wi) / ggx.G1(wo);
        const float w = schlick_weight(dot(wo, h));
        s += g * (1 - w);
        b += g * w;
      }
      scale[r * kMu + m] = float(s / kSamples);
      bias[r * kMu + m] = float(b / kSamples);
      avg_s += 2 * mu * scale[r * kMu + m] / kMu;
      avg_b += 2 * mu * bias[r * kMu + m] / kMu;
    }
    avg_scale[r] = float(avg_s);
    avg_bias[r] = float(avg_b);
  }
};

const Tables &tables() {
  static const Tables t;
  return t;
}

}  // namespace

const GgxAlbedoTables &ggx_albedo_tables() {
  static const GgxAlbedoTables pointers = [] {
    const Tables &tb = tables();
    return GgxAlbedoTables{tb.scale.data(), tb.bias.data(), tb.avg_scale.data(), tb.avg_bias.data()};
  }();
  return pointers;
}

}  // namespace tessera
