// UsdGeom.Camera: perspective and orthographic projection over the (already conformed)
// aperture, clipping range and thin-lens depth of field.
#pragma once

#include "math/vec.h"

namespace tessera {

struct Camera {
  double xform[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};  // camera to world
  bool orthographic = false;
  // USD units: tenths of a scene unit (so "mm" for a centimetre scene), as authored.
  float focal_length = 50, horizontal_aperture = 20.955f, vertical_aperture = 15.2908f;
  float horizontal_aperture_offset = 0, vertical_aperture_offset = 0;
  float near = 1, far = 1e6f;        // clippingRange, scene units along the view axis
  float f_stop = 0;                   // 0 disables depth of field
  float focus_distance = 0;           // scene units
};

struct Ray {
  Vec3 o, d;  // d is unit length
  float tmin = 0, tmax = kInf;
};

// A ray cone (integrator/vertex.h): width at the ray's origin, spread angle (radians).
struct RayCone {
  float width = 0, spread = 0;
};

class CameraModel {
 public:
  CameraModel() = default;
  CameraModel(const Camera &c, int width, int height);
  // (x, y) in continuous pixel coordinates of the full image, y pointing down.
  Ray generate(float x, float y, Vec2 u_lens) const;
  // Whether generate() uses its lens sample (depth of field on a perspective camera).
  bool has_lens() const { return !c_.orthographic && lens_radius_ > 0; }
  // Distance along the view axis (camera-space -Z) of a world-space point.
  float view_depth(Vec3 p) const { return -xf_.inverse_point(p).z; }
  const Transform &transform() const { return xf_; }
  // What generate() reads, for code that makes many rays at once with its operations
  // (integrator/path_stream.cpp, for a pinhole: perspective without a lens).
  bool is_pinhole() const { return !c_.orthographic && !(lens_radius_ > 0); }
  const Camera &camera() const { return c_; }
  // The cone of a camera ray: a pixel's angle for a perspective camera (the lens's
  // aperture is not counted), a pixel's width for an orthographic one.
  RayCone pixel_cone() const { return pixel_cone_; }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  Camera c_;
  Transform xf_;
  int width_ = 1, height_ = 1;
  float lens_radius_ = 0;
  RayCone pixel_cone_;
};

}  // namespace tessera
