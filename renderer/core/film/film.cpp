#include "film/film.h"

#include <stdexcept>

namespace tessera {

const std::vector<AovInfo> &aov_table() {
  static const std::vector<AovInfo> table = {
      {Aov::color, "color", 4},         {Aov::alpha, "alpha", 1},
      {Aov::depth, "depth", 1},         {Aov::normal, "normal", 3},
      {Aov::position, "position", 3},   {Aov::albedo, "albedo", 3},
      {Aov::prim_id, "primId", 1},      {Aov::instance_id, "instanceId", 1},
      {Aov::sample_count, "sampleCount", 1}, {Aov::emission, "emission", 3},
      {Aov::direct, "direct", 3},       {Aov::indirect, "indirect", 3},
      {Aov::volume, "volume", 3},
  };
  return table;
}

AovInfo find_aov(const std::string &name) {
  std::string known;
  for (const AovInfo &a : aov_table()) {
    if (name == a.name) return a;
    known += (known.empty() ? "" : ", ") + std::string(a.name);
  }
  throw std::invalid_argument("unknown AOV '" + name + "' (the core knows: " + known + ")");
}

void PixelAccumulator::add(const PathSample &s) {
  ++count_;
  L_ += s.L;
  emission_ += s.emission;
  direct_ += s.direct;
  indirect_ += s.indirect;
  volume_ += s.volume;
  albedo_ += s.albedo;
  alpha_ += s.alpha;
  if (s.hit && (!closest_.hit || s.depth < closest_.depth)) closest_ = s;
}

void PixelAccumulator::resolve(Aov aov, float *out) const {
  const float inv = count_ ? 1.0f / float(count_) : 0.0f;
  auto put3 = [&](Vec3 v) { out[0] = v.x, out[1] = v.y, out[2] = v.z; };
  switch (aov) {
    case Aov::color: put3(L_ * inv); out[3] = alpha_ * inv; return;
    case Aov::alpha: out[0] = alpha_ * inv; return;
    case Aov::depth: out[0] = closest_.hit ? closest_.depth : kInf; return;
    case Aov::normal: put3(closest_.hit ? closest_.normal : Vec3(0)); return;
    case Aov::position: put3(closest_.hit ? closest_.position : Vec3(0)); return;
    case Aov::albedo: put3(albedo_ * inv); return;
    case Aov::prim_id: out[0] = closest_.hit ? closest_.prim_id : -1; return;
    case Aov::instance_id: out[0] = closest_.hit ? closest_.instance_id : -1; return;
    case Aov::sample_count: out[0] = float(count_); return;
    case Aov::emission: put3(emission_ * inv); return;
    case Aov::direct: put3(direct_ * inv); return;
    case Aov::indirect: put3(indirect_ * inv); return;
    case Aov::volume: put3(volume_ * inv); return;
  }
}

}  // namespace tessera
