// A UsdVol Volume in the core: its shader constants, the grids that feed them, its
// transform, and the two queries tracking needs (coefficients at a point; majorant
// segments along a ray, by a DDA through the density grid's block majorants).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "camera/camera.h"
#include "math/vec.h"
#include "volumes/grid.h"

namespace tessera {

struct VolumeShader {
  float density = 1;                  // multiplies the density field (or is the density)
  Vec3 scattering{1, 1, 1};           // sigma_s per unit density
  Vec3 absorption{0, 0, 0};           // sigma_a per unit density
  Vec3 emission{0, 0, 0};             // emitted radiance Le (the medium emits sigma_a Le)
  float blackbody = 0;                // scale of blackbody Le from the temperature field
  float temperature_scale = 1;        // field value -> Kelvin
  float anisotropy = 0;               // Henyey-Greenstein g
};

struct MediumCoefficients {
  Vec3 sigma_a{0}, sigma_s{0};
  Vec3 emitted{0};  // sigma_a * Le: radiance added per unit length
};

struct MajorantSegment {
  float t0, t1;
  float sigma_bar;  // bounds sigma_t (every channel) over [t0, t1]
};

struct BlackbodyTable {
  std::vector<Vec3> rgb;  // entry i: temperature i * max_kelvin / (size - 1)
  float max_kelvin = 0;
  Vec3 lookup(float kelvin) const;
};

class VolumeInstance;

// Walks a ray's majorant segments through one volume lazily, so tracking that stops early
// (a scattering event, an opaque shadow) never pays for the rest of the DDA.
class MajorantIterator {
 public:
  MajorantIterator(const VolumeInstance &v, Vec3 o, Vec3 d, float tmin, float tmax);
  // The next segment with sigma_bar > 0 (consecutive equal cells merged); false at the end.
  bool next(MajorantSegment *out);

 private:
  bool next_cell(MajorantSegment *out);
  const VolumeGrid *grid_ = nullptr;
  float per_density_ = 0;
  bool done_ = true, box_pending_ = false;
  MajorantSegment box_{0, 0, 0};
  float t_ = 0, t1_ = 0;
  int cell_[3] = {0, 0, 0}, step_[3] = {0, 0, 0};
  float next_[3] = {0, 0, 0}, delta_[3] = {0, 0, 0};
  bool have_pending_ = false;
  MajorantSegment pending_{0, 0, 0};
};

class VolumeInstance {
 public:
  VolumeShader shader;
  int32_t prim_id = -1;
  std::shared_ptr<VolumeGrid> density, temperature, emission, color;
  bool has_box = false;
  Vec3 box_lo{0}, box_hi{0};  // local space, for a constant density
  // A volume with neither a density grid nor a box holds no medium (e.g. a sequence
  // frame whose file is missing): it keeps its id so a later frame can refill it.
  bool empty() const { return !density && !has_box; }

  void set_transform(const double *local_to_world_usd);
  // World-space bounds of where the medium can be non-zero.
  Vec3 world_lo() const { return world_lo_; }
  Vec3 world_hi() const { return world_hi_; }

  MediumCoefficients at(Vec3 world_p, const BlackbodyTable &bb) const;
  // Appends majorant segments of [tmin, tmax] along the ray (unit d) with sigma_bar > 0.
  void majorant_segments(Vec3 o, Vec3 d, float tmin, float tmax, std::vector<MajorantSegment> &out) const;
  bool overlaps(Vec3 o, Vec3 d, float tmin, float tmax) const;
  float max_sigma_t_per_density() const {
    return empty() ? 0.0f : shader.density * max_component(shader.scattering + shader.absorption);
  }

 private:
  friend class MajorantIterator;
  Transform local_to_world_;
  Transform index_to_world_[4];  // density, temperature, emission, color
  Vec3 world_lo_{0}, world_hi_{0};
};

}  // namespace tessera
