// UsdLux DomeLight with a constant colour: uniform radiance from every direction,
// sampled uniformly over the sphere.
#include <cmath>

#include "lights/light.h"
#include "sampling/warp.h"

namespace tessera {

bool sample_dome(const LightInstance &l, Vec3, Vec2 u, LightSample *out) {
  out->wi = sample_uniform_sphere(u);
  out->dist = kInf;
  out->Li = l.L;
  out->pdf = kUniformSpherePdf;
  out->delta = false;
  return true;
}

}  // namespace tessera
