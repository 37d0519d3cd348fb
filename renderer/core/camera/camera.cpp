#include "camera/camera.h"

#include "sampling/warp.h"

namespace tessera {

CameraModel::CameraModel(const Camera &c, int width, int height)
    : c_(c), xf_(Transform::from_usd(c.xform)), width_(width), height_(height) {
  if (!c.orthographic && c.f_stop > 0 && c.focus_distance > 0) {
    // focalLength is in tenths of a scene unit; the aperture diameter is f / N.
    lens_radius_ = (c.focal_length / 10) / (2 * c.f_stop);
  }
  const float pixel = c.vertical_aperture / float(std::max(1, height));  // tenths of a unit
  if (c.orthographic) {
    pixel_cone_.width = pixel / 10 * length(xf_.vector(Vec3(0, 1, 0)));
  } else {
    pixel_cone_.spread = pixel / std::max(1e-8f, c.focal_length);
  }
}

// integrator/path_stream.cpp's generate_pinhole repeats the pinhole case's operations.
Ray CameraModel::generate(float x, float y, Vec2 u_lens) const {
  const float sx = x / float(width_), sy = y / float(height_);
  // Film coordinates on the aperture (tenths of a scene unit), +Y up.
  const float fx = c_.horizontal_aperture_offset + (sx - 0.5f) * c_.horizontal_aperture;
  const float fy = c_.vertical_aperture_offset + (0.5f - sy) * c_.vertical_aperture;
  Vec3 o, d;
  if (c_.orthographic) {
    o = Vec3(fx / 10, fy / 10, 0);
    d = Vec3(0, 0, -1);
  } else {
    d = normalize(Vec3(fx, fy, -c_.focal_length));
    o = Vec3(0);
    if (lens_radius_ > 0) {
      Vec2 l = sample_concentric_disk(u_lens);
      Vec3 lens(l.x * lens_radius_, l.y * lens_radius_, 0);
      Vec3 focus = d * (c_.focus_distance / -d.z);
      o = lens;
      d = normalize(focus - lens);
    }
  }
  // Clipping planes are distances along the view axis.
  const float inv_z = 1 / std::max(1e-8f, -d.z);
  float tmin = c_.near * inv_z, tmax = c_.far * inv_z;
  Vec3 wo = xf_.point(o);
  Vec3 wd = xf_.vector(d);
  float scale = length(wd);
  Ray r;
  r.o = wo;
  r.d = wd / scale;
  r.tmin = tmin * scale;
  r.tmax = tmax * scale;
  return r;
}

}  // namespace tessera
