// UsdLux RectLight: a one-sided rectangle in the light's XY plane emitting along -Z,
// sampled uniformly in solid angle (Urena, Fajardo, King 2013, "An Area-Preserving
// Parametrization for Spherical Rectangles"). Set-up runs in double precision so that
// small, far rectangles keep a usable solid angle.
// With `inputs:texture:file` the image modulates the radiance across the rectangle in
// UsdLux's orientation: the image's first texel (top left) at the light's (+X, +Y)
// corner, its last (bottom right) at (-X, -Y), so the image reads unmirrored from the
// front (-Z side). Sampling stays uniform in solid angle; the texture only weighs the
// samples.
#include <cmath>

#include "lights/area_light.h"
#include "sampling/warp.h"

namespace tessera {

namespace {

struct SphericalRect {
  double x0, y0, x1, y1, z0;  // rectangle extents in the local frame of the shading point
  double b0, b1, k, S;
  Vec3 x, y, z;               // local frame (world directions)
  bool valid = false;
};

double safe_acos(double v) { return std::acos(std::fmax(-1.0, std::fmin(1.0, v))); }

struct D3 {
  double x, y, z;
};
D3 dcross(D3 a, D3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
D3 dnormalize(D3 a) {
  double l = std::sqrt(a.x * a.x + a.y * a.y + a.z * a.z);
  return {a.x / l, a.y / l, a.z / l};
}
double ddot(D3 a, D3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

SphericalRect setup(const LightInstance &l, Vec3 o) {
  SphericalRect r;
  Vec3 ex = l.u * 2, ey = l.v * 2;
  Vec3 s = l.p0 - l.u - l.v;
  double exl = length(ex), eyl = length(ey);
  if (exl == 0 || eyl == 0) return r;
  r.x = ex / float(exl);
  r.y = ey / float(eyl);
  r.z = cross(r.x, r.y);
  Vec3 d = s - o;
  double z0 = dot(d, r.z);
  if (z0 > 0) {
    r.z = -r.z;
    z0 = -z0;
  }
  if (std::fabs(z0) < 1e-12) return r;
  r.z0 = z0;
  r.x0 = dot(d, r.x);
  r.y0 = dot(d, r.y);
  r.x1 = r.x0 + exl;
  r.y1 = r.y0 + eyl;
  D3 v00{r.x0, r.y0, z0}, v01{r.x0, r.y1, z0}, v10{r.x1, r.y0, z0}, v11{r.x1, r.y1, z0};
  D3 n0 = dnormalize(dcross(v00, v10)), n1 = dnormalize(dcross(v10, v11));
  D3 n2 = dnormalize(dcross(v11, v01)), n3 = dnormalize(dcross(v01, v00));
  double g0 = safe_acos(-ddot(n0, n1)), g1 = safe_acos(-ddot(n1, n2));
  double g2 = safe_acos(-ddot(n2, n3)), g3 = safe_acos(-ddot(n3, n0));
  r.b0 = n0.z;
  r.b1 = n2.z;
  r.k = 2 * M_PI - g2 - g3;
  r.S = g0 + g1 - r.k;
  r.valid = r.S > 1e-10 && std::isfinite(r.S);
  return r;
}

bool in_front(const LightInstance &l, Vec3 p) { return l.two_sided || dot(p - l.p0, l.n) > 0; }

// The radiance at point q of the rectangle (the texture's texel there, times L).
Vec3 radiance_at(const LightInstance &l, Vec3 q) {
  if (!l.texture) return l.L;
  const Vec3 d = q - l.p0;
  const float x = dot(d, l.u) / dot(l.u, l.u), y = dot(d, l.v) / dot(l.v, l.v);  // [-1, 1]
  return l.L * l.texture->lookup(0.5f - 0.5f * x, 0.5f - 0.5f * y, false);
}

}  // namespace

bool RectLight::prepare(const Light &a, const Transform &xf, LightInstance *l) {
  l->p0 = xf.point(Vec3(0));
  l->u = xf.vector(Vec3(a.width / 2, 0, 0));
  l->v = xf.vector(Vec3(0, a.height / 2, 0));
  l->n = normalize(xf.normal(Vec3(0, 0, -1)));
  l->area = 4 * length(cross(l->u, l->v));
  if (!(l->area > 0)) return false;
  l->L = a.normalize ? a.radiance / l->area : a.radiance;
  if (l->texture && !(luminance(l->texture->mean_area()) > 0)) return false;  // a black image
  return true;
}

bool RectLight::sample(const LightInstance &l, Vec3 p, Vec2 u, LightSample *out) {
  if (!in_front(l, p)) return false;
  SphericalRect r = setup(l, p);
  if (!r.valid) return false;
  double au = u.x * r.S + r.k;
  double fu = (std::cos(au) * r.b0 - r.b1) / std::sin(au);
  double cu = std::copysign(1.0, fu) / std::sqrt(fu * fu + r.b0 * r.b0);
  cu = std::fmax(-1.0, std::fmin(1.0, cu));
  double xu = -(cu * r.z0) / std::sqrt(std::fmax(1e-30, 1 - cu * cu));
  xu = std::fmax(r.x0, std::fmin(r.x1, xu));
  double dd = std::sqrt(xu * xu + r.z0 * r.z0);
  double h0 = r.y0 / std::sqrt(dd * dd + r.y0 * r.y0);
  double h1 = r.y1 / std::sqrt(dd * dd + r.y1 * r.y1);
  double hv = h0 + u.y * (h1 - h0), hv2 = hv * hv;
  double yv = hv2 < 1 - 1e-12 ? (hv * dd) / std::sqrt(1 - hv2) : r.y1;
  Vec3 local_offset = r.x * float(xu) + r.y * float(yv) + r.z * float(r.z0);
  float dist = length(local_offset);
  if (!(dist > 0)) return false;
  out->wi = local_offset / dist;
  out->dist = dist;
  out->Li = radiance_at(l, p + local_offset);
  out->pdf = float(1 / r.S);
  out->delta = false;
  return true;
}

Vec3 RectLight::radiance(const LightInstance &l, Vec3 p, Vec3 wi, float dist) {
  if (!l.texture) return flat_radiance(l, wi);
  return (l.two_sided || dot(l.n, wi) < 0) ? radiance_at(l, p + wi * dist) : Vec3(0);
}

float RectLight::pdf(const LightInstance &l, Vec3 p, Vec3, float) {
  if (!in_front(l, p)) return 0;
  SphericalRect r = setup(l, p);
  return r.valid ? float(1 / r.S) : 0;
}

bool RectLight::intersect(const LightInstance &l, Vec3 o, Vec3 d, float tmin, float tmax, float *t) {
  float denom = dot(d, l.n);
  if (denom == 0) return false;
  float th = dot(l.p0 - o, l.n) / denom;
  if (!(th > tmin && th < tmax)) return false;
  Vec3 q = o + d * th - l.p0;
  if (std::fabs(dot(q, l.u)) > dot(l.u, l.u) || std::fabs(dot(q, l.v)) > dot(l.v, l.v)) return false;
  *t = th;
  return true;
}

float RectLight::power(const LightInstance &l, float) {
  return l.texture ? flat_power(l) * luminance(l.L * l.texture->mean_area()) / luminance(l.L) : flat_power(l);
}

void RectLight::bounds(const LightInstance &l, Vec3 *lo, Vec3 *hi) { parallelogram_bounds(l, lo, hi); }

}  // namespace tessera
