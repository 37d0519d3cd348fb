#include "materials/sheen.h"

#include <algorithm>
#include <array>

#include "math/bits.h"
#include "sampling/sobol.h"
#include "sampling/warp.h"

namespace tessera {

namespace {

constexpr int kMu = 32, kRough = 32, kSamples = 4096;

struct SheenTable {
  std::array<float, kMu * kRough> e{};
  std::array<float, kRough> peak{};
  // Cosine-weighted samples of a fixed (0,2)-sequence: the same table on every machine.
  // 4M evaluations, a few ms, paid by the first fuzz shading point.
  SheenTable() {
    for (int r = 0; r < kRough; ++r) {
      const float rough = sheen_r(float(r) / (kRough - 1));
      for (int m = 0; m < kMu; ++m) {
        const float mu = (m + 0.5f) / kMu;
        const Vec3 wo(safe_sqrt(1 - mu * mu), 0, mu);
        double sum = 0;
        for (int i = 0; i < kSamples; ++i) {
          const Vec2 u{to_unit_float(sobol_dimension0(uint32_t(i))), to_unit_float(sobol_dimension1(uint32_t(i)))};
          const Vec3 wi = sample_cosine_hemisphere(u);
          if (wi.z <= 0) continue;
          sum += sheen_f_cos(rough, wo, wi) / (wi.z * kInvPi);
        }
        e[r * kMu + m] = float(sum / kSamples);
        peak[r] = std::max(peak[r], e[r * kMu + m]);
      }
    }
  }
};

const SheenTable &table() {
  static const SheenTable t;
  return t;
}

}  // namespace

float sheen_albedo(float mu, float fuzz_roughness) {
  const SheenTable &t = table();
  // Rows at fuzz_roughness k / (kRough - 1) (sheen_r applied inside), columns cell-centred in mu.
  const float fm = std::clamp(clamp01(mu) * kMu - 0.5f, 0.0f, float(kMu - 1));
  const float fr = clamp01(fuzz_roughness) * (kRough - 1);
  const int m0 = std::min(int(fm), kMu - 1), m1 = std::min(m0 + 1, kMu - 1);
  const int r0 = std::min(int(fr), kRough - 1), r1 = std::min(r0 + 1, kRough - 1);
  const float tm = fm - float(m0), tr = fr - float(r0);
  auto at = [&](int rr, int mm) { return t.e[rr * kMu + mm]; };
  const float lo = at(r0, m0) * (1 - tm) + at(r0, m1) * tm;
  const float hi = at(r1, m0) * (1 - tm) + at(r1, m1) * tm;
  return lo * (1 - tr) + hi * tr;
}

float sheen_normalization(float fuzz_roughness) {
  const SheenTable &t = table();
  const float fr = clamp01(fuzz_roughness) * (kRough - 1);
  const int r0 = std::min(int(fr), kRough - 1), r1 = std::min(r0 + 1, kRough - 1);
  // The larger of the two rows' peaks, so interpolated albedos never exceed 1 either.
  return 1 / std::max(1.0f, std::max(t.peak[r0], t.peak[r1]));
}

}  // namespace tessera
