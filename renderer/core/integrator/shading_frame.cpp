#include "integrator/shading_frame.h"

#include <algorithm>

namespace tessera {

Frame shading_frame(const SurfacePoint &sp, Vec3 tn, Vec3 wo) {
  if (tn.x == 0 && tn.y == 0 && tn.z == 1) return Frame::from_normal(sp.ns);
  Vec3 t = sp.dpdu - sp.ns * dot(sp.dpdu, sp.ns);
  Frame base = Frame::from_normal(sp.ns);
  if (length_squared(t) > 0) {
    t = normalize(t);
    base.s = t;
    base.t = cross(sp.ns, t);
    if (dot(base.t, sp.dpdv) < 0) base.t = -base.t;
  }
  Vec3 n = normalize(base.to_world(Vec3(tn.x, tn.y, std::max(1e-4f, tn.z))));
  if (!is_finite(n)) return Frame::from_normal(sp.ns);
  // A mapped normal below the surface (strong maps on smooth normals) would shade from
  // inside it: lift it to just above the geometric tangent plane.
  const float c = dot(n, sp.ng);
  if (c < 1e-3f) n = normalize(n + sp.ng * (1e-3f - c));
  // Seen at a grazing angle, a normal tilted towards the viewer mirrors wo into the
  // surface, where the specular lobe's samples die and its highlights go black (dark
  // blotches on a glossy normal-mapped floor). Bend it to the normal that mirrors wo just
  // above the geometric plane instead, as Cycles and Iray do; normals that mirror wo
  // above it are left alone.
  const float wo_ng = dot(wo, sp.ng);
  if (wo_ng > 0) {
    const Vec3 r = n * (2 * dot(wo, n)) - wo;
    const float floor = std::min(0.9f * wo_ng, 0.01f);
    if (dot(r, sp.ng) < floor) {
      const Vec3 lifted = normalize(r + sp.ng * (floor - dot(r, sp.ng)));
      const Vec3 half = normalize(wo + lifted);
      if (is_finite(half)) n = half;
    }
  }
  return Frame::from_normal(n);
}

}  // namespace tessera
