// UsdLux DiskLight's sampling over a math policy (lights/light_sample.h): disk.cpp runs
// it on one point, the path stream on its lanes. A point uniform on the disk's area
// through the concentric map; one side emits.
#pragma once

#include "lights/light_sample.h"
#include "sampling/warp.h"

namespace tessera {

// The disk centre + u cos + v sin (u, v its radii along its axes), unit normal n on its
// emitting side.
template <class M>
struct DiskOf {
  typename M::V centre, u, v, n;
  typename M::F area;
};

template <class M>
inline LightSampleOf<M> sample_disk_light(const DiskOf<M> &d, typename M::V L, typename M::V p, typename M::F ux,
                                          typename M::F uy, typename M::Mask active) {
  typename M::F dx, dy;
  sample_concentric_disk<M>(ux, uy, &dx, &dy);
  return area_sample<M>(p, d.centre + d.u * dx + d.v * dy, d.n, typename M::Mask{}, d.area, L, active);
}

}  // namespace tessera
