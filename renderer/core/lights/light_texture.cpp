#include "lights/light_texture.h"

#include "lights/latlong.h"

#include <algorithm>
#include <cmath>

namespace tessera {

namespace {

// The CDF of n values into cdf[0..n] (cdf[0] = 0, cdf[n] = 1); uniform when they sum
// to 0. Returns their sum. Sums in double: a row of a large map loses no small cells.
double build_cdf(const float *func, int n, float *cdf) {
  double sum = 0;
  cdf[0] = 0;
  for (int i = 0; i < n; ++i) {
    sum += double(func[i]);
    cdf[i + 1] = float(sum);
  }
  if (sum > 0) {
    double acc = 0;
    for (int i = 0; i < n; ++i) {
      acc += double(func[i]);
      cdf[i + 1] = float(acc / sum);
    }
  } else {
    for (int i = 1; i <= n; ++i) cdf[i] = float(double(i) / n);
  }
  cdf[n] = 1;
  return sum;
}

}  // namespace

Distribution2D::Distribution2D(const std::vector<float> &func, int n_u, int n_v) : n_u_(n_u), n_v_(n_v) {
  conditional_cdf_.resize(size_t(n_v) * size_t(n_u + 1));
  std::vector<float> row_sums(n_v);
  for (int j = 0; j < n_v; ++j)
    row_sums[j] = float(build_cdf(&func[size_t(j) * n_u], n_u, &conditional_cdf_[size_t(j) * (n_u + 1)]));
  marginal_cdf_.resize(n_v + 1);
  build_cdf(row_sums.data(), n_v, marginal_cdf_.data());
}

// lights/latlong.h's templates, on one point.
Vec2 Distribution2D::sample(Vec2 u, float *pdf) const {
  Vec2 st;
  sample_distribution<ScalarMath>(*this, u.x, u.y, true, &st.x, &st.y, pdf);
  return st;
}

float Distribution2D::pdf(Vec2 p) const { return distribution_pdf<ScalarMath>(*this, p.x, p.y, true); }

LightTexture::LightTexture(const float *rgb, int width, int height)
    : width_(width), height_(height), texels_(rgb, rgb + size_t(width) * size_t(height) * 3) {
  // Negative and non-finite texels would make the density meaningless: black.
  for (float &v : texels_)
    if (!(v > 0) || !std::isfinite(v)) v = 0;
  double area[3] = {0, 0, 0}, sphere[3] = {0, 0, 0}, sphere_weight = 0;
  std::vector<float> lum(size_t(width) * height);
  for (int j = 0; j < height; ++j) {
    const double w = std::sin(M_PI * (j + 0.5) / height);
    for (int i = 0; i < width; ++i) {
      const Vec3 c = texel(i, j);
      lum[size_t(j) * width + i] = luminance(c);
      const double rgbd[3] = {c.x, c.y, c.z};
      for (int k = 0; k < 3; ++k) {
        area[k] += rgbd[k];
        sphere[k] += rgbd[k] * w;
      }
    }
    sphere_weight += w * width;
  }
  const double n = double(width) * height;
  mean_area_ = Vec3(float(area[0] / n), float(area[1] / n), float(area[2] / n));
  mean_latlong_ = Vec3(float(sphere[0] / sphere_weight), float(sphere[1] / sphere_weight),
                       float(sphere[2] / sphere_weight));
  // The density: the largest luminance over the 3x3 texels whose bilinear footprint
  // reaches into each texel (longitude wraps, latitude clamps), times sin(theta) at
  // the row's centre (the lat-long map's solid angle per texel).
  std::vector<float> func(size_t(width) * height);
  for (int j = 0; j < height; ++j) {
    const float w = float(std::sin(M_PI * (j + 0.5) / height));
    for (int i = 0; i < width; ++i) {
      float m = 0;
      for (int dj = -1; dj <= 1; ++dj) {
        const int jj = std::max(0, std::min(height - 1, j + dj));
        for (int di = -1; di <= 1; ++di) {
          const int ii = (i + di + width) % width;
          m = std::max(m, lum[size_t(jj) * width + ii]);
        }
      }
      func[size_t(j) * width + i] = m * w;
    }
  }
  // At most kMaxDistributionWidth x kMaxDistributionHeight cells (Cycles' default
  // importance map resolution): each cell the mean over the texels it overlaps, so that
  // the CDFs stay in cache while a large map's texels are sampled. Smaller maps get a
  // cell per texel.
  const int nu = std::min(width, kMaxDistributionWidth), nv = std::min(height, kMaxDistributionHeight);
  if (nu == width && nv == height) {
    distribution_ = Distribution2D(func, width, height);
    return;
  }
  std::vector<float> cells(size_t(nu) * nv);
  for (int cj = 0; cj < nv; ++cj) {
    const int j0 = int(int64_t(cj) * height / nv), j1 = std::max(j0 + 1, int((int64_t(cj + 1) * height + nv - 1) / nv));
    for (int ci = 0; ci < nu; ++ci) {
      const int i0 = int(int64_t(ci) * width / nu), i1 = std::max(i0 + 1, int((int64_t(ci + 1) * width + nu - 1) / nu));
      double sum = 0;
      for (int j = j0; j < std::min(j1, height); ++j)
        for (int i = i0; i < std::min(i1, width); ++i) sum += func[size_t(j) * width + i];
      cells[size_t(cj) * nu + ci] = float(sum / (double(std::min(j1, height) - j0) * (std::min(i1, width) - i0)));
    }
  }
  distribution_ = Distribution2D(cells, nu, nv);
}

Vec3 LightTexture::lookup(float s, float t, bool wrap_s) const {
  const float x = s * float(width_) - 0.5f, y = t * float(height_) - 0.5f;
  if (!(std::fabs(x) < 1e7f) || !(std::fabs(y) < 1e7f)) return Vec3(0);
  const float fx = std::floor(x), fy = std::floor(y);
  const float ax = x - fx, ay = y - fy;
  int i0 = int(fx), i1 = i0 + 1;
  if (wrap_s) {
    i0 = ((i0 % width_) + width_) % width_;
    i1 = ((i1 % width_) + width_) % width_;
  } else {
    i0 = std::max(0, std::min(width_ - 1, i0));
    i1 = std::max(0, std::min(width_ - 1, i1));
  }
  const int j0 = std::max(0, std::min(height_ - 1, int(fy)));
  const int j1 = std::max(0, std::min(height_ - 1, int(fy) + 1));
  const Vec3 top = texel(i0, j0) * (1 - ax) + texel(i1, j0) * ax;
  const Vec3 bottom = texel(i0, j1) * (1 - ax) + texel(i1, j1) * ax;
  return top * (1 - ay) + bottom * ay;
}

}  // namespace tessera
