// Textures held whole in memory, MIP pyramid included, and sampled here rather than
// through OpenImageIO's TextureSystem: a TextureSystem lookup costs about 1.8 us (option
// decoding, ellipse set-up, a tile-cache query per probe and level), which made texture
// lookups half of a textured render's time. textures.cpp decides which files qualify (a
// pyramid within a share of the cache limit) and copies their levels out of the file;
// the rest keep going through the TextureSystem.
//
// Texels are kept in the file's own precision (8-bit, 16-bit, half or float; 1 to 4
// channels as in the file) and turned into float as OpenImageIO's TextureSystem turns
// them (8-bit code * (1/255), 16-bit * (1/65535), half exactly), so a production 4K map
// of 8-bit RGBA takes 85 MB rather than 341 MB as float, and every lookup equals the one
// the TextureSystem computes from the same tiles.
//
// The lookups follow OpenImageIO's texel conventions (st over the image, texel centres at
// (i + 0.5) / width, its wrap functions and its closest-texel rounding), so point lookups
// return the very texel the TextureSystem would, and bilinear lookups at the finest level
// its very value. Bilinear lookups always read and blend 4 channels (a texel's channels
// and whatever follows them, discarded), as OpenImageIO does: 4-wide vector arithmetic.
// Filtered lookups: the footprint's minor axis picks the MIP level (trilinear between
// two), and up to 8 probes spaced along the major axis average it (anisotropic), or one
// probe at the major axis's level (the trilinear filter for wide cones after rough
// bounces).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace tessera {

class ResidentTexture {
 public:
  enum class Wrap : uint8_t { black, clamp, periodic, mirror };
  // How texels are stored: unsigned 8-bit and 16-bit codes (normalised), IEEE half, float.
  enum class Format : uint8_t { u8, u16, f16, f32 };
  static size_t element_size(Format f) { return f == Format::u8 ? 1 : f == Format::f32 ? 4 : 2; }

  struct Level {
    int width = 0, height = 0;
    // Rows from the image's top, `channels` elements of the format a texel, followed by
    // kPadding elements (any value: read by 4-channel loads of the last texel, unused).
    std::vector<uint8_t> texels;
  };
  static constexpr int kPadding = 4;
  // The bytes a level of this size needs in `Level::texels` (padding included).
  static size_t level_bytes(int width, int height, int channels, Format format) {
    return (size_t(width) * size_t(height) * size_t(channels) + kPadding) * element_size(format);
  }

  // `levels` from the finest down, each half the one above (rounded down, at least 1),
  // each `level_bytes` long.
  ResidentTexture(std::vector<Level> levels, int channels, Format format, Wrap wrap_s, Wrap wrap_t);

  // The first `channels` (1..4) values at OIIO's st (t down the image) over the footprint
  // of the derivatives; zero derivatives: bilinear at the finest level. `point`: the
  // closest texel at the finest level (the comparison mode of configure_textures).
  // Thread-safe and free of locks and of OpenImageIO (the lanes call it).
  void lookup(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, bool anisotropic, bool point,
              float out[4]) const;

  // The texels' size (padding not counted).
  size_t bytes() const { return bytes_; }
  int channels() const { return channels_; }
  Format format() const { return format_; }

 private:
  template <class T>
  void lookup_as(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, bool anisotropic,
                 float out[4]) const;
  template <class T>
  void closest_as(float s, float t, float out[4]) const;

  std::vector<Level> levels_;
  int channels_;
  Format format_;
  Wrap wrap_s_, wrap_t_;
  size_t bytes_ = 0;
};

}  // namespace tessera
