// The lights the path stream samples across its lanes, and whose hits by BSDF-sampled
// rays it weighs there: emissive triangles and the UsdLux rect (untextured), sphere,
// disk, cylinder and distant lights, and domes (constant and textured), whose emission
// the lanes also add where rays leave the scene. Each kind's arithmetic is its own
// template (lights/rect.h, sphere.h, disk.h, cylinder.h, distant.h, dome.h,
// spherical_triangle.h), which the scalar light code runs too, so a lane computes one
// path at a time's bits. Textured rects and triangles are sampled lane by lane through
// Scene::sample_scene_light.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "geometry/scene.h"
#include "lights/light_sample.h"
#include "math/lanes.h"

namespace tessera {

// Fields of the LightInstances lights[chosen[i]] on the lanes of a mask: gathered, or
// read once and broadcast where every lane of the mask chose the same light (a scene
// with one light).
class LightGather {
 public:
  static_assert(sizeof(LightInstance) % 4 == 0);
  static constexpr int kWords = int(sizeof(LightInstance) / 4);
  LightGather(const LightInstance *lights, lanes::U chosen, lanes::I mask);
  lanes::F field(size_t offset) const {
    if (one_) return lanes::splat(one_words_[offset / 4]);
    return lanes::gather(words_, first_ + int(offset / 4), mask_);
  }
  lanes::V3 field3(size_t offset) const { return {field(offset), field(offset + 4), field(offset + 8)}; }
  // A one-byte field (an enum or a bool) as an integer.
  lanes::I byte(size_t offset) const {
    const lanes::I word = one_ ? lanes::I{} + reinterpret_cast<const int32_t *>(one_words_)[offset / 4]
                               : lanes::gather(reinterpret_cast<const int32_t *>(words_), first_ + int(offset / 4), mask_);
    return (word >> int(8 * (offset % 4))) & 0xFF;
  }
  lanes::I mask() const { return mask_; }
  // fn(light, lanes) for each light chosen on the lanes of m (a subset of the mask), with
  // the lanes that chose it: a light whose data is not per lane (a dome's map) is read
  // once for its lanes.
  template <class Fn>
  void for_each_light(lanes::I m, Fn &&fn) const {
    const LightInstance *lights = reinterpret_cast<const LightInstance *>(words_);
    for (uint32_t left = lanes::bits(m); left;) {
      const uint32_t index = chosen_[__builtin_ctz(left)];
      const lanes::I same = m & (lanes::I)(chosen_ == index);
      fn(lights[index], same);
      left &= ~lanes::bits(same);
    }
  }

 private:
  const float *words_;
  lanes::U chosen_;
  lanes::I first_;
  lanes::I mask_;
  const float *one_words_ = nullptr;  // the one light all lanes chose, or null
  bool one_ = false;
};

// Per light of `scene` (its index in lights()): 1 if the lanes sample it and weigh its
// hits, else 0.
std::vector<int32_t> lane_lights(const Scene &scene);

// Light samples from p, (ux, uy) in [0,1)^2, of the lights `light` gathered, on its mask
// (where each lane's light is a lane light: domes, constant and textured, among them).
LightSampleOf<lanes::LaneMath> sample_lane_lights(const LightGather &light, lanes::V3 p, lanes::F ux, lanes::F uy);

// For the lanes of light's mask whose rays, from `from` along wi, hit a lane light (an
// area light: rect, sphere, disk or cylinder) at distance dist: its radiance back along the ray
// and the density that light sampling from `from` gives the direction (light_radiance
// and light_pdf, without the light's selection probability).
lanes::V3 lane_light_radiance(const LightGather &light, lanes::V3 wi);
lanes::F lane_light_pdf(const LightGather &light, lanes::V3 from, lanes::V3 wi, lanes::F dist);

// For the lanes of m whose rays, along wi, left the scene: the radiance an infinite light
// l (a dome, or a distant light's cone) sends back along them, and the density light
// sampling gives wi (light_radiance and light_pdf; 0 and 0 for a delta distant light).
lanes::V3 lane_infinite_light(const LightInstance &l, lanes::I m, lanes::V3 wi, lanes::F *pdf);

}  // namespace tessera
