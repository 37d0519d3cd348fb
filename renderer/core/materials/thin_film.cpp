#include "materials/thin_film.h"

#include <algorithm>
#include <cmath>

#include "materials/fresnel.h"

namespace tessera {

namespace {

constexpr int kOrders = 3;  // Fourier terms m = 1..3 of the Airy series

struct Polarised {
  float p, s;
};

// Reflectance of a smooth interface for p and s polarisation, relative index eta, at
// cos_theta on the incident side; total internal reflection gives 1.
Polarised fresnel_polarised(float cos_theta, float eta) {
  const float c = clamp01(cos_theta);
  const float sin2_t = (1 - c * c) / (eta * eta);
  if (sin2_t >= 1) return {1, 1};
  const float ct = std::sqrt(1 - sin2_t);
  const float rs = (c - eta * ct) / (c + eta * ct);
  const float rp = (eta * c - ct) / (eta * c + ct);
  return {rp * rp, rs * rs};
}

// The phase change of reflection on a dielectric of index n3 seen from the film (n2) at
// cos2: Belcour & Barla's conductor phase with no extinction. (p, s) in radians.
Polarised dielectric_phase(float cos2, float n2, float n3) {
  const float sin2 = 1 - cos2 * cos2;
  const float a = n3 * n3 - n2 * n2 * sin2;
  const float u2 = std::max(0.0f, a), v = safe_sqrt(-a);
  const float phi_s = std::atan2(2 * n2 * v * cos2, u2 + v * v - sqr(n2 * cos2));
  const float phi_p = std::atan2(-2 * n2 * n3 * n3 * cos2 * v, sqr(n3 * n3 * cos2) - n2 * n2 * (u2 + v * v));
  return {phi_p, phi_s};
}

// The XYZ matching functions' spectral integral of cos(2 pi opd k + shift) over wavenumber
// k, each normalised to 1 at opd = 0: the transforms of Belcour & Barla's Gaussian fits
// (positions in 1/m, opd in metres).
Vec3 sensitivity(float opd, Vec3 shift) {
  const float phase = 2 * kPi * opd;
  const float val[3] = {5.4856e-13f, 4.4201e-13f, 5.2481e-13f};
  const float pos[3] = {1.6810e+06f, 1.7953e+06f, 2.2084e+06f};
  const float var[3] = {4.3278e+09f, 9.3046e+09f, 6.6121e+09f};
  Vec3 xyz;
  for (int i = 0; i < 3; ++i)
    xyz[i] = val[i] * std::sqrt(2 * kPi * var[i]) * std::cos(pos[i] * phase + shift[i]) *
             std::exp(-var[i] * phase * phase);
  xyz.x += 9.7470e-14f * std::sqrt(2 * kPi * 4.5282e+09f) * std::cos(2.2399e+06f * phase + shift.x) *
           std::exp(-4.5282e+09f * phase * phase);
  return xyz / 1.0685e-7f;
}

Vec3 xyz_to_rgb(Vec3 c) {
  // CIE 1931 RGB, illuminant E (MaterialX's XYZ_TO_RGB): rows sum to 1.
  return {2.3706743f * c.x - 0.9000405f * c.y - 0.4706338f * c.z,
          -0.5138850f * c.x + 1.4253036f * c.y + 0.0885814f * c.z,
          0.0052982f * c.x - 0.0146949f * c.y + 1.0093968f * c.z};
}

// What the substrate gives the series: its reflectance and phase per polarisation and
// channel, at cos2 inside the film.
struct Substrate {
  Vec3 r_p, r_s, phi_p, phi_s;
};

template <class SubstrateAt>
Vec3 airy(const ThinFilm &film, float cos1, SubstrateAt substrate_at) {
  const float n1 = std::max(1e-3f, film.ambient_ior);
  const float n2 = std::max(film.film_ior, n1);
  const float c1 = clamp01(cos1);
  const float sin2_2 = (1 - c1 * c1) * sqr(n1 / n2);
  const float c2 = safe_sqrt(1 - sin2_2);
  const Polarised r12 = fresnel_polarised(c1, n2 / n1);
  const Polarised t121{1 - r12.p, 1 - r12.s};
  const Substrate sub = substrate_at(c2, n2);
  // The phase of reflection at the film's top seen from inside (Belcour & Barla's phi21):
  // pi for s; pi for p up to Brewster's angle, 0 beyond it.
  const float cos_brewster = std::cos(std::atan(n2 / n1));
  const float phi21_p = c1 < cos_brewster ? 0.0f : kPi, phi21_s = kPi;
  const float opd = 2 * n2 * c2 * (film.thickness_nm * 1e-9f);

  // One polarisation: the DC term R12 + T121^2 R23 / (1 - R12 R23) and the Fourier terms
  // C_m = (that - T121) r123^m, each through the sensitivity at m times the path and phase.
  auto series = [&](float r12x, float t121x, Vec3 r23, Vec3 phi23, float phi21) {
    Vec3 r, cm, r123;
    for (int ch = 0; ch < 3; ++ch) {
      const float rs = sqr(t121x) * r23[ch] / std::max(1e-7f, 1 - r12x * r23[ch]);
      r[ch] = r12x + rs;
      cm[ch] = rs - t121x;
      r123[ch] = safe_sqrt(r12x * r23[ch]);
    }
    for (int m = 1; m <= kOrders; ++m) {
      cm = cm * r123;
      r += cm * sensitivity(float(m) * opd, (phi23 + Vec3(phi21)) * float(m)) * 2.0f;
    }
    return r;
  };
  const Vec3 xyz = (series(r12.p, t121.p, sub.r_p, sub.phi_p, phi21_p) +
                    series(r12.s, t121.s, sub.r_s, sub.phi_s, phi21_s)) *
                   0.5f;
  return vmax(Vec3(0), vmin(Vec3(1), xyz_to_rgb(xyz)));
}

template <class F>
PiecewiseFresnel at_nodes(F f) {
  PiecewiseFresnel out;
  for (int k = 0; k < PiecewiseFresnel::kNodes; ++k) out.node[k] = f(PiecewiseFresnel::node_cosine(k));
  return out;
}

}  // namespace

Vec3 thin_film_dielectric(const ThinFilm &film, float substrate_ior, float cos_theta) {
  const float n3 = std::max(1e-3f, substrate_ior);
  return airy(film, cos_theta, [&](float c2, float n2) {
    const Polarised r = fresnel_polarised(c2, n3 / n2);
    const Polarised phi = dielectric_phase(c2, n2, n3);
    return Substrate{Vec3(r.p), Vec3(r.s), Vec3(phi.p), Vec3(phi.s)};
  });
}

Vec3 thin_film_f82(const ThinFilm &film, Vec3 f0, Vec3 b, float cos_theta) {
  return airy(film, cos_theta, [&](float c2, float n2) {
    const float mu = clamp01(c2);
    const Vec3 f = vmax(Vec3(0), vmin(Vec3(1), fresnel_schlick(f0, mu) - b * (mu * std::pow(1 - mu, 6.0f))));
    Vec3 phi;
    for (int ch = 0; ch < 3; ++ch) {
      // Schlick's f0 as a real IOR (MaterialX's mx_f0_to_ior, clamped as there).
      const float s = std::sqrt(std::clamp(f0[ch], 0.01f, 0.99f));
      phi[ch] = (1 + s) / (1 - s) < n2 ? kPi : 0.0f;
    }
    return Substrate{f, f, phi, phi};
  });
}

PiecewiseFresnel thin_film_dielectric_nodes(const ThinFilm &film, float substrate_ior) {
  return at_nodes([&](float c) { return thin_film_dielectric(film, substrate_ior, c); });
}

PiecewiseFresnel thin_film_f82_nodes(const ThinFilm &film, Vec3 f0, Vec3 b) {
  return at_nodes([&](float c) { return thin_film_f82(film, f0, b, c); });
}

}  // namespace tessera
