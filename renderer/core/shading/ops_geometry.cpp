// The shading point's geometric inputs (MaterialX position, normal, tangent, bitangent,
// viewdirection), in object or world space. All but the view direction come from the
// mesh at the hit's barycentrics, so the cut-out filter and the light sampler (which have
// no SurfacePoint) see the same values as the shading step: position carries its
// footprint derivatives (a 3-D pattern or a triplanar lookup filters by them), the
// directions none.
#include <cmath>

#include "geometry/scene.h"
#include "shading/ops.h"
#include "shading/program.h"

namespace tessera {

namespace {

void put3(ShadingRegister *out, Vec3 v, Vec3 dx = Vec3(0), Vec3 dy = Vec3(0)) {
  const float vv[4] = {v.x, v.y, v.z, 0}, xx[4] = {dx.x, dx.y, dx.z, 0}, yy[4] = {dy.x, dy.y, dy.z, 0};
  for (int c = 0; c < 4; ++c) out->v[c] = vv[c], out->dx[c] = xx[c], out->dy[c] = yy[c];
}

Vec3 safe_normalize(Vec3 v) {
  const float l = length(v);
  return l > 0 ? v / l : Vec3(0);
}

struct Corners {
  Vec3 p0, p1, p2;
  float w0, w1, w2;
};

Corners corners(const ShadingContext &ctx) {
  const uint32_t *t = &ctx.mesh->triangles[3 * size_t(ctx.triangle)];
  return {ctx.mesh->points[t[0]], ctx.mesh->points[t[1]], ctx.mesh->points[t[2]], 1 - ctx.b1 - ctx.b2, ctx.b1,
          ctx.b2};
}

Vec3 object_normal(const ShadingContext &ctx, const Corners &k) {
  const Mesh &m = *ctx.mesh;
  if (!m.normals.empty()) {
    const Vec3 *n = &m.normals[3 * size_t(ctx.triangle)];
    return safe_normalize(n[0] * k.w0 + n[1] * k.w1 + n[2] * k.w2);
  }
  return safe_normalize(cross(k.p1 - k.p0, k.p2 - k.p0));
}

// dP/du in object space: the mesh's tangents when it has them, else from its uvs.
Vec3 object_tangent(const ShadingContext &ctx, const Corners &k, float *handedness) {
  const Mesh &m = *ctx.mesh;
  *handedness = 1;
  if (!m.tangents.empty()) {
    const float *c = &m.tangents[12 * size_t(ctx.triangle)];
    *handedness = c[3] < 0 ? -1.f : 1.f;
    return safe_normalize(Vec3(c[0], c[1], c[2]) * k.w0 + Vec3(c[4], c[5], c[6]) * k.w1 +
                          Vec3(c[8], c[9], c[10]) * k.w2);
  }
  if (m.uvs.empty()) return Vec3(0);
  const Vec2 *uv = &m.uvs[3 * size_t(ctx.triangle)];
  const float du1 = uv[1].x - uv[0].x, dv1 = uv[1].y - uv[0].y, du2 = uv[2].x - uv[0].x, dv2 = uv[2].y - uv[0].y;
  const float det = du1 * dv2 - du2 * dv1;
  if (det == 0) return Vec3(0);
  *handedness = det < 0 ? -1.f : 1.f;
  return safe_normalize(((k.p1 - k.p0) * dv2 - (k.p2 - k.p0) * dv1) / det);
}

}  // namespace

bool run_geometry_op(OpCode code, const std::array<float, kMaxOpParams> &params, const ShadingContext &ctx,
                     ShadingRegister *out) {
  if (code < OpCode::position || code > OpCode::viewdirection) return false;
  put3(out, Vec3(0));
  const bool world = params[0] != 0 && ctx.xf != nullptr;
  if (code == OpCode::viewdirection) {
    put3(out, params[0] != 0 || !ctx.xf ? ctx.view : safe_normalize(ctx.xf->inverse_vector(ctx.view)));
    return true;
  }
  if (!ctx.mesh) return true;
  const Corners k = corners(ctx);
  switch (code) {
    case OpCode::position: {
      const Vec3 p = k.p0 * k.w0 + k.p1 * k.w1 + k.p2 * k.w2;
      const Vec3 e1 = k.p1 - k.p0, e2 = k.p2 - k.p0;
      const Vec3 dx = e1 * ctx.db1dx + e2 * ctx.db2dx, dy = e1 * ctx.db1dy + e2 * ctx.db2dy;
      if (world)
        put3(out, ctx.xf->point(p), ctx.xf->vector(dx), ctx.xf->vector(dy));
      else
        put3(out, p, dx, dy);
      return true;
    }
    case OpCode::normal: {
      const Vec3 n = object_normal(ctx, k);
      put3(out, world ? safe_normalize(ctx.xf->normal(n)) : n);
      return true;
    }
    case OpCode::tangent:
    case OpCode::bitangent: {
      float w;
      Vec3 t = object_tangent(ctx, k, &w);
      Vec3 n = object_normal(ctx, k);
      if (world) t = safe_normalize(ctx.xf->vector(t)), n = safe_normalize(ctx.xf->normal(n));
      put3(out, code == OpCode::tangent ? t : safe_normalize(cross(n, t) * w));
      return true;
    }
    default: return false;
  }
}

}  // namespace tessera
