#include "materials/piecewise_fresnel.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "materials/fresnel.h"
#include "materials/ggx_albedo.h"
#include "materials/microfacet.h"
#include "sampling/sobol.h"

namespace tessera {

namespace {

constexpr int kMu = GgxAlbedoTables::kMu, kRough = GgxAlbedoTables::kRough, kSamples = 1024;
constexpr int kNodes = PiecewiseFresnel::kNodes;

// hat[(r * kMu + m) * kNodes + k]: the albedo of GGX at roughness row r and cosine m under
// Fresnel hat_k; avg[r * kNodes + k] its cosine-weighted average. The roughness rows and
// the (0,2)-sequence are ggx_albedo.cpp's; the cosines are end points, mu_m = m / (kMu - 1)
// (the first taken at 1e-3), not cell centres: a film's albedo still changes between the
// last centre and normal incidence, where a clamp was off by 3e-3. The average is that of
// the interpolated albedo, exactly, so the diffuse base's normalisation matches it.
struct HatTables {
  std::vector<float> hat, avg;

  HatTables() : hat(size_t(kRough) * kMu * kNodes, 0.0f), avg(size_t(kRough) * kNodes, 0.0f) {
    // Rows in parallel, each row's sums on one thread: the same tables on any thread
    // count; isolated as ggx_albedo.cpp's build (it may run inside a render's tile).
    tbb::this_task_arena::isolate([this] {
      tbb::parallel_for(0, kRough, [this](int r) { build_row(r); });
    });
  }

  void build_row(int r) {
    const GGX ggx{roughness_to_alpha(float(r) / (kRough - 1))};
    double row_avg[kNodes] = {};
    constexpr double h = 1.0 / (kMu - 1);
    for (int m = 0; m < kMu; ++m) {
      const float mu = m == 0 ? 1e-3f : float(m * h);
      const Vec3 wo(safe_sqrt(1 - mu * mu), 0, mu);
      // 2 mu hat_m(mu) integrated over the interpolation's hats: the ends h^2 / 3 and
      // h - h^2 / 3, the others 2 mu_m h.
      const double w = m == 0 ? h * h / 3 : m == kMu - 1 ? h - h * h / 3 : 2 * (m * h) * h;
      double sums[kNodes] = {};
      for (int i = 0; i < kSamples; ++i) {
        Vec2 u{to_unit_float(sobol_dimension0(uint32_t(i))), to_unit_float(sobol_dimension1(uint32_t(i)))};
        const Vec3 h = ggx.sample_visible_normal(wo, u);
        const Vec3 wi = reflect(wo, h);
        if (wi.z <= 0) continue;
        const double g = ggx.G2(wo, wi) / ggx.G1(wo);
        const float f = std::sqrt(clamp01(dot(wo, h))) * float(kNodes - 1);
        const int k = std::min(kNodes - 2, int(f));
        const double t = f - float(k);
        sums[k] += g * (1 - t);
        sums[k + 1] += g * t;
      }
      for (int k = 0; k < kNodes; ++k) {
        const float e = float(sums[k] / kSamples);
        hat[(size_t(r) * kMu + m) * kNodes + k] = e;
        row_avg[k] += w * e;
      }
    }
    for (int k = 0; k < kNodes; ++k) avg[size_t(r) * kNodes + k] = float(row_avg[k]);
  }
};

const HatTables &hat_tables() {
  static const HatTables t;
  return t;
}

Vec3 weighted_sum(const PiecewiseFresnel &f, const float *w) {
  Vec3 s(0);
  for (int k = 0; k < kNodes; ++k) s += f.node[k] * w[k];
  return s;
}

// Linear interpolation coordinate into n samples: cell-centred (mu) or end points (roughness).
void locate(float x, int n, bool centred, int *i0, int *i1, float *t) {
  float f = centred ? clamp01(x) * float(n) - 0.5f : clamp01(x) * float(n - 1);
  f = std::min(float(n - 1), std::max(0.0f, f));
  *i0 = int(f);
  *i1 = std::min(n - 1, *i0 + 1);
  *t = f - float(*i0);
}

}  // namespace

Vec3 PiecewiseFresnel::average() const {
  // 2 c hat_k(c) dc with c = x^2 is 4 x^3 hat_k(x) dx over the uniform nodes x_k: each
  // hat's integral in closed form, once.
  static const std::array<float, kNodes> weight = [] {
    std::array<float, kNodes> w{};
    const double h = 1.0 / (kNodes - 1);
    // integral of 4 x^3 (x - a) / h over [a, a + h] (rising) and (b - x) / h over [b - h, b]
    auto rising = [h](double a) {
      const double b = a + h;
      return (0.8 * (std::pow(b, 5) - std::pow(a, 5)) - a * (std::pow(b, 4) - std::pow(a, 4))) / h;
    };
    auto falling = [h](double b) {
      const double a = b - h;
      return (b * (std::pow(b, 4) - std::pow(a, 4)) - 0.8 * (std::pow(b, 5) - std::pow(a, 5))) / h;
    };
    for (int k = 0; k < kNodes; ++k) {
      const double x = k * h;
      double s = 0;
      if (k > 0) s += rising(x - h);
      if (k < kNodes - 1) s += falling(x + h);
      w[k] = float(s);
    }
    return w;
  }();
  Vec3 s(0);
  for (int k = 0; k < kNodes; ++k) s += node[k] * weight[k];
  return s;
}

Vec3 ggx_albedo(const PiecewiseFresnel &f, float mu, float alpha) {
  const HatTables &tb = hat_tables();
  int m0, m1, r0, r1;
  float tm, tr;
  locate(mu, kMu, false, &m0, &m1, &tm);
  locate(std::sqrt(clamp01(alpha)), kRough, false, &r0, &r1, &tr);
  auto cell = [&](int r, int m) { return weighted_sum(f, tb.hat.data() + (size_t(r) * kMu + m) * kNodes); };
  const Vec3 lo = cell(r0, m0) * (1 - tm) + cell(r0, m1) * tm;
  const Vec3 hi = cell(r1, m0) * (1 - tm) + cell(r1, m1) * tm;
  return lo * (1 - tr) + hi * tr;
}

Vec3 ggx_average_albedo(const PiecewiseFresnel &f, float alpha) {
  const HatTables &tb = hat_tables();
  int r0, r1;
  float tr;
  locate(std::sqrt(clamp01(alpha)), kRough, false, &r0, &r1, &tr);
  return weighted_sum(f, tb.avg.data() + size_t(r0) * kNodes) * (1 - tr) +
         weighted_sum(f, tb.avg.data() + size_t(r1) * kNodes) * tr;
}

}  // namespace tessera
