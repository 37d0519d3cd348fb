#include "volumes/tracking.h"

#include <algorithm>
#include <cmath>
#include <optional>

namespace tessera {

namespace {

struct Interval {
  float t0, t1, sigma_bar;
};

// The majorant intervals of a ray: walked lazily when one volume is crossed (the usual
// case), merged into elementary intervals of summed majorants when several overlap.
class Intervals {
 public:
  Intervals(const VolumeSet &set, Vec3 o, Vec3 d, float tmin, float tmax) {
    const VolumeInstance *only = nullptr;
    int crossed = 0;
    for (const VolumeInstance &v : *set.volumes)
      if (v.overlaps(o, d, tmin, tmax)) {
        only = &v;
        ++crossed;
      }
    if (crossed == 1) {
      lazy_.emplace(*only, o, d, tmin, tmax);
    } else if (crossed > 1) {
      gather_intervals(set, o, d, tmin, tmax, merged_);
    }
  }
  bool next(Interval *out) {
    if (lazy_) {
      MajorantSegment s;
      if (!lazy_->next(&s)) return false;
      *out = {s.t0, s.t1, s.sigma_bar};
      return true;
    }
    if (index_ >= merged_.size()) return false;
    *out = merged_[index_++];
    return true;
  }

 private:
  static void gather_intervals(const VolumeSet &set, Vec3 o, Vec3 d, float tmin, float tmax,
                               std::vector<Interval> &out);
  std::optional<MajorantIterator> lazy_;
  std::vector<Interval> merged_;
  size_t index_ = 0;
};

// Elementary intervals of constant total majorant: the sum over overlapping volumes.
void Intervals::gather_intervals(const VolumeSet &set, Vec3 o, Vec3 d, float tmin, float tmax,
                                 std::vector<Interval> &out) {
  thread_local std::vector<MajorantSegment> segments;
  segments.clear();
  out.clear();
  for (const VolumeInstance &v : *set.volumes) v.majorant_segments(o, d, tmin, tmax, segments);
  if (segments.empty()) return;
  thread_local std::vector<float> cuts;
  cuts.clear();
  for (const MajorantSegment &s : segments) cuts.push_back(s.t0), cuts.push_back(s.t1);
  std::sort(cuts.begin(), cuts.end());
  cuts.erase(std::unique(cuts.begin(), cuts.end()), cuts.end());
  for (size_t i = 0; i + 1 < cuts.size(); ++i) {
    float mid = 0.5f * (cuts[i] + cuts[i + 1]), sigma = 0;
    for (const MajorantSegment &s : segments)
      if (s.t0 <= mid && mid < s.t1) sigma += s.sigma_bar;
    if (sigma > 0) out.push_back({cuts[i], cuts[i + 1], sigma});
  }
}

struct PointMedium {
  Vec3 sigma_a{0}, sigma_s{0}, emitted{0};
  float anisotropy = 0;
};

PointMedium medium_at(const VolumeSet &set, Vec3 p, Rng &rng, bool need_phase) {
  PointMedium m;
  float best = -1;
  for (const VolumeInstance &v : *set.volumes) {
    Vec3 lo = v.world_lo(), hi = v.world_hi();
    if (p.x < lo.x || p.y < lo.y || p.z < lo.z || p.x > hi.x || p.y > hi.y || p.z > hi.z) continue;
    MediumCoefficients c = v.at(p, *set.blackbody);
    m.sigma_a += c.sigma_a;
    m.sigma_s += c.sigma_s;
    m.emitted += c.emitted;
    if (need_phase) {
      // Overlapping volumes: the phase function of one, chosen by its share of scattering
      // (reservoir sampling keeps this a single pass).
      float w = luminance(c.sigma_s);
      if (w > 0) {
        best = best < 0 ? w : best + w;
        if (rng.uniform() * best < w) m.anisotropy = v.shader.anisotropy;
      }
    }
  }
  return m;
}

float average(Vec3 v) { return (v.x + v.y + v.z) / 3; }

}  // namespace

// Tentative collisions along the ray: exponential steps against each interval's
// majorant. `on_collision(t, sigma_bar)` returns false to stop; so does this.
template <class OnCollision>
bool for_each_collision(const VolumeSet &set, Vec3 o, Vec3 d, float tmin, float tmax, Rng &rng,
                        OnCollision on_collision) {
  Intervals intervals(set, o, d, tmin, tmax);
  Interval iv;
  while (intervals.next(&iv)) {
    float t = iv.t0;
    for (;;) {
      t -= std::log1p(-rng.uniform()) / iv.sigma_bar;
      if (t >= iv.t1) break;
      if (!on_collision(t, iv.sigma_bar)) return false;
    }
  }
  return true;
}

MediumEvent sample_free_flight(const VolumeSet &set, Vec3 o, Vec3 d, float tmin, float tmax, Rng &rng,
                               Vec3 *emitted) {
  MediumEvent ev;
  Vec3 w(1);
  const bool escaped = for_each_collision(set, o, d, tmin, tmax, rng, [&](float t, float sigma_bar) {
    const Vec3 p = o + d * t;
    const PointMedium m = medium_at(set, p, rng, true);
    *emitted += w * m.emitted / sigma_bar;
    const Vec3 sigma_n = vmax(Vec3(0), Vec3(sigma_bar) - m.sigma_a - m.sigma_s);
    // History-aware probabilities: proportional to each event's weighted coefficient.
    const float pa = average(m.sigma_a * w), ps = average(m.sigma_s * w), pn = average(sigma_n * w);
    const float c = pa + ps + pn;
    const float xi = rng.uniform() * c;
    if (!(c > 0) || xi < pa) {
      ev.kind = MediumEvent::absorb;
      ev.t = t;
      ev.p = p;
      return false;
    }
    if (xi < pa + ps) {
      ev.kind = MediumEvent::scatter;
      ev.t = t;
      ev.p = p;
      ev.weight = w * m.sigma_s * (c / (sigma_bar * ps));
      ev.anisotropy = m.anisotropy;
      return false;
    }
    w = w * sigma_n * (c / (sigma_bar * pn));
    return true;
  });
  if (escaped) ev.weight = w;
  return ev;
}

Vec3 transmittance(const VolumeSet &set, Vec3 o, Vec3 d, float tmin, float tmax, Rng &rng) {
  Vec3 T(1);
  for_each_collision(set, o, d, tmin, tmax, rng, [&](float t, float sigma_bar) {
    const PointMedium m = medium_at(set, o + d * t, rng, false);
    T = T * vmax(Vec3(0), Vec3(1) - (m.sigma_a + m.sigma_s) / sigma_bar);
    const float mx = max_component(T);
    if (mx <= 0) {
      T = Vec3(0);
      return false;
    }
    if (mx < 0.1f) {
      // Russian roulette keeps long, dense shadow rays cheap without bias.
      const float q = 1 - mx;
      if (rng.uniform() < q) {
        T = Vec3(0);
        return false;
      }
      T = T / (1 - q);
    }
    return true;
  });
  return T;
}

}  // namespace tessera
