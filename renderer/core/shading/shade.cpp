// The shading step: a hit's program run over its ray cone's footprint.
#include <cmath>

#include "geometry/scene.h"
#include "shading/program.h"

namespace tessera {

namespace {

// How the barycentrics (b1, b2) change along a vector x in the plane of the triangle with
// edges e1 = p1 - p0, e2 = p2 - p0: x = db1 e1 + db2 e2, solved in the least-squares sense
// (x is projected onto the plane).
struct BarycentricGradient {
  Vec3 e1, e2;
  float a11, a12, a22, inv_det;
  BarycentricGradient(Vec3 p0, Vec3 p1, Vec3 p2) : e1(p1 - p0), e2(p2 - p0) {
    a11 = dot(e1, e1), a12 = dot(e1, e2), a22 = dot(e2, e2);
    const float det = difference_of_products(a11, a22, a12, a12);
    inv_det = det > 0 ? 1 / det : 0;
  }
  void along(Vec3 x, float *db1, float *db2) const {
    const float r1 = dot(x, e1), r2 = dot(x, e2);
    *db1 = difference_of_products(a22, r1, a12, r2) * inv_det;
    *db2 = difference_of_products(a11, r2, a12, r1) * inv_det;
  }
};

// Where a hit's program runs: its triangle, barycentrics and footprint.
ShadingContext shading_context(const Scene &scene, const Hit &hit, const SurfacePoint &sp, Vec3 dir, float cone_width,
                               bool anisotropic) {
  const Instance &inst = scene.instance(hit.instance);
  const Mesh &mesh = scene.mesh(inst.mesh);
  ShadingContext ctx;
  ctx.mesh = &mesh;
  ctx.triangle = hit.triangle;
  ctx.b1 = hit.b1;
  ctx.b2 = hit.b2;
  ctx.anisotropic = anisotropic;
  ctx.xf = inst.identity ? nullptr : &inst.xf;
  ctx.view = dir;
  if (cone_width > 0 && std::isfinite(cone_width)) {
    // The cone's footprint on the surface is an ellipse: its minor axis is the cone's
    // width, its major axis width / |cos| along the ray's projection onto the plane.
    const Vec3 n = sp.ng;
    const float c = dot(dir, n);
    Vec3 major = dir - n * c;
    const float len = length(major);
    Vec3 ax, ay;
    if (len > 1e-6f) {
      major = major / len;
      ax = major * (cone_width / std::max(std::fabs(c), 1e-3f));
      ay = cross(n, major) * cone_width;
    } else {
      const Frame f = Frame::from_normal(n);
      ax = f.s * cone_width;
      ay = f.t * cone_width;
    }
    auto to_world = [&](Vec3 p) { return inst.identity ? p : inst.xf.point(p); };
    const uint32_t *corner = &mesh.triangles[3 * size_t(hit.triangle)];
    const BarycentricGradient g(to_world(mesh.points[corner[0]]), to_world(mesh.points[corner[1]]),
                                to_world(mesh.points[corner[2]]));
    g.along(ax, &ctx.db1dx, &ctx.db2dx);
    g.along(ay, &ctx.db1dy, &ctx.db2dy);
  }
  return ctx;
}

}  // namespace

PreviewSurface shade(const Scene &scene, const Hit &hit, const SurfacePoint &sp, Vec3 dir, float cone_width,
                     bool anisotropic) {
  PreviewSurface m = scene.material(sp.material);
  const ShadingProgram *program = scene.program(sp.material);
  if (!program) return m;
  program->shade(shading_context(scene, hit, sp, dir, cone_width, anisotropic), &m);
  return m;
}

OpenPbrSurface shade_openpbr(const Scene &scene, const Hit &hit, const SurfacePoint &sp, Vec3 dir, float cone_width,
                             bool anisotropic) {
  const OpenPbrSurface *constant = scene.openpbr(sp.material);
  OpenPbrSurface m = constant ? *constant : OpenPbrSurface{};
  const ShadingProgram *program = scene.program(sp.material);
  if (!program) return m;
  program->shade(shading_context(scene, hit, sp, dir, cone_width, anisotropic), &m);
  return m;
}

}  // namespace tessera
