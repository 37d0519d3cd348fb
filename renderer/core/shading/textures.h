// Texture files through OpenImageIO's TextureSystem (one per process, its tile cache
// bounded by configure_textures): MIP-mapped, filtered lookups over a footprint in st,
// UDIM sets, and a fallback where a file cannot be read. OIIO's headers stay in
// textures.cpp; the rest of the core sees the opaque TextureRef.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace tessera {

class ResidentTexture;

// UsdUVTexture wrapS / wrapT; `metadata` is the spec's useMetadata (the file's own modes).
enum class TextureWrap : uint8_t { black, clamp, repeat, mirror, metadata };
// "black" | "clamp" | "repeat" | "mirror" | "metadata"; throws std::invalid_argument.
TextureWrap parse_texture_wrap(const std::string &name);

// A texture file resolved once in the TextureSystem: its handle (or, for a `<UDIM>` path,
// one per tile of the set), its channel count, whether it can be read at all.
class TextureRef {
 public:
  TextureRef(std::string path, TextureWrap wrap_s, TextureWrap wrap_t);
  // rgba at USD st (t up, (0, 0) the image's lower left) filtered over the footprint
  // whose st derivatives along the two screen axes are given; the channel rules of
  // UsdUVTexture: 1 channel (v, v, v, 1), 2 (v, v, v, a), 3 (r, g, b, 1). Returns false
  // (rgba untouched) where the file or the UDIM tile cannot be read: the caller's fallback.
  // `anisotropic` false filters trilinearly over the footprint's major axis (one probe per
  // level instead of up to 8): for rays after rough bounces, whose footprints are wide.
  bool lookup(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, float rgba[4],
              bool anisotropic = true) const;
  const std::string &path() const { return path_; }
  bool readable() const { return readable_; }
  int channels() const { return channels_; }
  // Held in memory (texture_resident.h) rather than sampled by the TextureSystem.
  bool resident() const { return resident_ != nullptr; }

 private:
  void warn_once(const std::string &message) const;
  // The TextureSystem's lookup (files that are not resident): n channels into v.
  bool lookup_system(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, bool anisotropic, int n,
                     float v[4]) const;

  std::string path_;
  TextureWrap wrap_s_, wrap_t_;
  bool readable_ = false;
  int channels_ = 0;
  void *handle_ = nullptr;        // OIIO::TextureSystem::TextureHandle*
  // Held in memory and sampled without the TextureSystem (texture_resident.h); null: the
  // file goes through the TextureSystem.
  std::shared_ptr<const ResidentTexture> resident_;
  bool udim_ = false;
  std::vector<void *> tiles_;     // UDIM: handle per tile, utile + vtile * utiles_ (null: none)
  std::vector<std::shared_ptr<const ResidentTexture>> resident_tiles_;  // beside tiles_
  int utiles_ = 0, vtiles_ = 0;
  mutable std::atomic<bool> warned_{false};
};

// tessera:textureCacheMemory: the tile cache's limit, process-wide (MB); a quarter of it
// (and at most half of that a file) is what resident textures may take, counted apart, in
// the files' own precision. TESSERA_TEXTURE_RESIDENT=0 in the environment keeps every file
// in the TextureSystem. `filtering`
// false makes every lookup a point lookup at the finest level (a comparison for tests).
void configure_textures(float max_memory_mb, bool filtering = true);

struct TextureStats {
  int64_t files_opened = 0;        // unique files
  int64_t cache_memory_bytes = 0;  // tile cache in use now (bounded by the limit)
  int64_t peak_tiles = 0;          // most tiles held at once
  int64_t bytes_read = 0;          // uncompressed pixel bytes read from files
  int64_t tile_lookups = 0;        // tile cache queries
  int64_t tile_misses = 0;         // of them, tiles that had to be read
  int64_t lookups = 0;             // texture lookups (TextureSystem and resident)
  int64_t resident_textures = 0;   // files held whole in memory (texture_resident.h)
  int64_t resident_bytes = 0;      // their pyramids' size
  float cache_memory_limit_mb = 0;
};
TextureStats texture_stats();

}  // namespace tessera
