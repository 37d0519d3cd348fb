#include "math/vec.h"

namespace tessera {

Transform Transform::from_usd(const double *u) {
  // USD: p' = p * U, so the column-vector matrix is U transposed: M[r][c] = U[c][r].
  double a[3][4];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) a[r][c] = u[c * 4 + r];
  double det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
               a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
               a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
  Transform t;
  t.det = det;
  double id = det != 0 ? 1.0 / det : 0.0;
  double b[3][3] = {{(a[1][1] * a[2][2] - a[1][2] * a[2][1]) * id,
                     (a[0][2] * a[2][1] - a[0][1] * a[2][2]) * id,
                     (a[0][1] * a[1][2] - a[0][2] * a[1][1]) * id},
                    {(a[1][2] * a[2][0] - a[1][0] * a[2][2]) * id,
                     (a[0][0] * a[2][2] - a[0][2] * a[2][0]) * id,
                     (a[0][2] * a[1][0] - a[0][0] * a[1][2]) * id},
                    {(a[1][0] * a[2][1] - a[1][1] * a[2][0]) * id,
                     (a[0][1] * a[2][0] - a[0][0] * a[2][1]) * id,
                     (a[0][0] * a[1][1] - a[0][1] * a[1][0]) * id}};
  for (int r = 0; r < 3; ++r) {
    double tr = -(b[r][0] * a[0][3] + b[r][1] * a[1][3] + b[r][2] * a[2][3]);
    for (int c = 0; c < 3; ++c) {
      t.m[r][c] = float(a[r][c]);
      t.inv[r][c] = float(b[r][c]);
    }
    t.m[r][3] = float(a[r][3]);
    t.inv[r][3] = float(tr);
  }
  return t;
}

}  // namespace tessera
