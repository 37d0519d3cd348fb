// Small textures held whole in memory, MIP pyramid included, and sampled here rather than
// through OpenImageIO's TextureSystem: a TextureSystem lookup costs about 1.8 us (option
// decoding, ellipse set-up, a tile-cache query per probe and level), which made texture
// lookups half of a textured render's time. textures.cpp decides which files qualify (a
// pyramid within a share of the cache limit) and copies their levels out of the cache;
// the rest keep going through the TextureSystem.
//
// The lookups follow OpenImageIO's texel conventions (st over the image, texel centres at
// (i + 0.5) / width, its wrap functions and its closest-texel rounding), so point lookups
// return the very texel the TextureSystem would. Filtered lookups: the footprint's minor
// axis picks the MIP level (trilinear between two), and up to 8 probes spaced along the
// major axis average it (anisotropic), or one probe at the major axis's level (the
// trilinear filter for wide cones after rough bounces).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace tessera {

class ResidentTexture {
 public:
  enum class Wrap : uint8_t { black, clamp, periodic, mirror };
  struct Level {
    int width = 0, height = 0;
    std::vector<float> texels;  // rows from the image's top, `channels` floats a texel
  };

  // `levels` from the finest down, each half the one above (rounded down, at least 1).
  ResidentTexture(std::vector<Level> levels, int channels, Wrap wrap_s, Wrap wrap_t);

  // The first `channels` (1..4) values at OIIO's st (t down the image) over the footprint
  // of the derivatives; zero derivatives: bilinear at the finest level. `point`: the
  // closest texel at the finest level (the comparison mode of configure_textures).
  void lookup(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, bool anisotropic, bool point,
              float out[4]) const;

  size_t bytes() const { return bytes_; }
  int channels() const { return channels_; }

 private:
  // The bilinear value at (s, t) of level `l`.
  void bilinear(int l, float s, float t, float v[4]) const;
  void closest(float s, float t, float out[4]) const;

  std::vector<Level> levels_;
  int channels_;
  Wrap wrap_s_, wrap_t_;
  size_t bytes_ = 0;
};

}  // namespace tessera
