// Small vector types for the kernel: float, POD, no dependencies.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace tessera {

constexpr float kPi = 3.14159265358979323846f;
constexpr float kInvPi = 0.31830988618379067154f;
constexpr float kInf = INFINITY;

struct Vec2 {
  float x = 0, y = 0;
};

struct Vec3 {
  float x = 0, y = 0, z = 0;
  constexpr Vec3() = default;
  constexpr Vec3(float x_, float y_, float z_) : x(x_), y(y_), z(z_) {}
  constexpr explicit Vec3(float v) : x(v), y(v), z(v) {}
  float operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  float &operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
};

inline Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
inline Vec3 operator*(Vec3 a, Vec3 b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
inline Vec3 operator*(Vec3 a, float s) { return {a.x * s, a.y * s, a.z * s}; }
inline Vec3 operator*(float s, Vec3 a) { return a * s; }
inline Vec3 operator/(Vec3 a, float s) { return a * (1.0f / s); }
inline Vec3 operator/(Vec3 a, Vec3 b) { return {a.x / b.x, a.y / b.y, a.z / b.z}; }
inline Vec3 &operator+=(Vec3 &a, Vec3 b) { return a = a + b; }
inline Vec3 &operator*=(Vec3 &a, Vec3 b) { return a = a * b; }
inline Vec3 &operator*=(Vec3 &a, float s) { return a = a * s; }

inline float dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline float abs_dot(Vec3 a, Vec3 b) { return std::fabs(dot(a, b)); }

// a*b - c*d without catastrophic cancellation. The product of two floats is exact in
// double, so one double subtraction gives the difference within an ulp of float: as
// precise as Kahan's fma algorithm, and cheaper on the baseline x86-64 target, where
// std::fma is a libm call rather than an instruction.
inline float difference_of_products(float a, float b, float c, float d) {
  return float(double(a) * double(b) - double(c) * double(d));
}

inline Vec3 cross(Vec3 a, Vec3 b) {
  return {difference_of_products(a.y, b.z, a.z, b.y), difference_of_products(a.z, b.x, a.x, b.z),
          difference_of_products(a.x, b.y, a.y, b.x)};
}

inline float length_squared(Vec3 a) { return dot(a, a); }
inline float length(Vec3 a) { return std::sqrt(dot(a, a)); }
inline Vec3 normalize(Vec3 a) { return a / length(a); }
inline float max_component(Vec3 a) { return std::max(a.x, std::max(a.y, a.z)); }
inline bool is_black(Vec3 a) { return a.x == 0 && a.y == 0 && a.z == 0; }
inline bool is_finite(Vec3 a) {
  return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z);
}
inline Vec3 lerp(float t, Vec3 a, Vec3 b) { return a * (1 - t) + b * t; }
inline Vec3 vmax(Vec3 a, Vec3 b) {
  return {std::max(a.x, b.x), std::max(a.y, b.y), std::max(a.z, b.z)};
}
inline Vec3 vmin(Vec3 a, Vec3 b) {
  return {std::min(a.x, b.x), std::min(a.y, b.y), std::min(a.z, b.z)};
}
// Rec.709 luminance: used only to weigh channels (light power, roulette), never for color.
inline float luminance(Vec3 c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

inline float sqr(float x) { return x * x; }
inline float safe_sqrt(float x) { return std::sqrt(std::max(0.0f, x)); }
inline float clamp01(float x) { return std::min(1.0f, std::max(0.0f, x)); }

// Orthonormal basis around a unit normal (Duff et al. 2017, "Building an
// Orthonormal Basis, Revisited").
struct Frame {
  Vec3 s, t, n;
  static Frame from_normal(Vec3 n) {
    float sign = std::copysign(1.0f, n.z);
    float a = -1.0f / (sign + n.z);
    float b = n.x * n.y * a;
    return {{1 + sign * n.x * n.x * a, sign * b, -sign * n.x}, {b, sign + n.y * n.y * a, -n.y}, n};
  }
  Vec3 to_local(Vec3 v) const { return {dot(v, s), dot(v, t), dot(v, n)}; }
  Vec3 to_world(Vec3 v) const { return s * v.x + t * v.y + n * v.z; }
};

// Affine transform, column-vector convention internally (p' = M p). Built from USD's
// row-vector matrices by transposing at the boundary.
struct Transform {
  float m[3][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}};
  float inv[3][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}};
  double det = 1;

  Vec3 point(Vec3 p) const {
    return {m[0][0] * p.x + m[0][1] * p.y + m[0][2] * p.z + m[0][3],
            m[1][0] * p.x + m[1][1] * p.y + m[1][2] * p.z + m[1][3],
            m[2][0] * p.x + m[2][1] * p.y + m[2][2] * p.z + m[2][3]};
  }
  Vec3 vector(Vec3 v) const {
    return {m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z};
  }
  Vec3 inverse_point(Vec3 p) const {
    return {inv[0][0] * p.x + inv[0][1] * p.y + inv[0][2] * p.z + inv[0][3],
            inv[1][0] * p.x + inv[1][1] * p.y + inv[1][2] * p.z + inv[1][3],
            inv[2][0] * p.x + inv[2][1] * p.y + inv[2][2] * p.z + inv[2][3]};
  }
  Vec3 inverse_vector(Vec3 v) const {
    return {inv[0][0] * v.x + inv[0][1] * v.y + inv[0][2] * v.z,
            inv[1][0] * v.x + inv[1][1] * v.y + inv[1][2] * v.z,
            inv[2][0] * v.x + inv[2][1] * v.y + inv[2][2] * v.z};
  }
  // Normals transform by the inverse transpose.
  Vec3 normal(Vec3 n) const {
    return {inv[0][0] * n.x + inv[1][0] * n.y + inv[2][0] * n.z,
            inv[0][1] * n.x + inv[1][1] * n.y + inv[2][1] * n.z,
            inv[0][2] * n.x + inv[1][2] * n.y + inv[2][2] * n.z};
  }
  Vec3 column(int c) const { return {m[0][c], m[1][c], m[2][c]}; }
  bool is_identity() const {
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        if (m[r][c] != (r == c ? 1.0f : 0.0f)) return false;
    return true;
  }

  // From a USD GfMatrix4d laid out row-major with row vectors (translation in row 3).
  static Transform from_usd(const double *rowmajor16);
};

}  // namespace tessera
