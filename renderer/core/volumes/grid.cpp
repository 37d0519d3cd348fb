#include "volumes/grid.h"

// NanoVDB.h (through grid_nano.h) must come before its samplers.
#include "volumes/grid_nano.h"

#include <nanovdb/util/SampleFromVoxels.h>

namespace tessera {

VolumeGrid::VolumeGrid() = default;
VolumeGrid::~VolumeGrid() = default;

size_t VolumeGrid::memory_bytes() const {
  return (nano_ ? nano_->handle.size() : 0) + block_max.size() * sizeof(float);
}

void VolumeGrid::index_bounds(int lo[3], int hi[3]) const {
  for (int a = 0; a < 3; ++a) lo[a] = index_lo_[a], hi[a] = index_hi_[a];
}

void VolumeGrid::local_bounds(Vec3 *lo, Vec3 *hi) const {
  Transform xf = Transform::from_usd(index_to_local_);
  Vec3 l(kInf), h(-kInf);
  for (int c = 0; c < 8; ++c) {
    // Half a voxel beyond the outer voxel centres: where trilinear lookups fall to zero.
    Vec3 p((c & 1) ? index_hi_[0] + 1.0f : index_lo_[0] - 1.0f, (c & 2) ? index_hi_[1] + 1.0f : index_lo_[1] - 1.0f,
           (c & 4) ? index_hi_[2] + 1.0f : index_lo_[2] - 1.0f);
    Vec3 w = xf.point(p);
    l = vmin(l, w);
    h = vmax(h, w);
  }
  *lo = l;
  *hi = h;
}

float VolumeGrid::sample_float(Vec3 p) const {
  if (!nano_ || !nano_->float_grid) return 0;
  auto acc = nano_->float_grid->getAccessor();
  auto sampler = nanovdb::createSampler<1>(acc);
  return sampler(nanovdb::Vec3f(p.x, p.y, p.z));
}

Vec3 VolumeGrid::sample_vec3(Vec3 p) const {
  if (!nano_ || !nano_->vec3_grid) return Vec3(0);
  auto acc = nano_->vec3_grid->getAccessor();
  auto sampler = nanovdb::createSampler<1>(acc);
  nanovdb::Vec3f v = sampler(nanovdb::Vec3f(p.x, p.y, p.z));
  return Vec3(v[0], v[1], v[2]);
}

}  // namespace tessera
