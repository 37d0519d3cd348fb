#include "shading/textures.h"

#include <OpenImageIO/imagecache.h>
#include <OpenImageIO/texture.h>

#include <cmath>
#include <cstdio>
#include <mutex>
#include <stdexcept>

namespace tessera {

namespace {

using OIIO::TextureOpt;
using OIIO::TextureSystem;
using OIIO::ustring;

// The process's TextureSystem. Its own (not OIIO's shared one): another library in the
// process that uses the shared system keeps its settings.
TextureSystem *texture_system() {
  static TextureSystem *ts = [] {
    TextureSystem *t = TextureSystem::create(false);
    // Untiled files are read in 64x64 tiles and MIP-mapped on demand, so a plain PNG
    // behaves like a .tx in the cache (slower to open, the same lookups).
    t->attribute("autotile", 64);
    t->attribute("automip", 1);
    t->attribute("max_memory_MB", 1024.0f);
    // Errors are read (and reported once per texture) here, not printed by OIIO.
    t->attribute("max_errors_per_file", 1);
    t->attribute("statistics:level", 0);
    return t;
  }();
  return ts;
}

// The calling thread's state in the TextureSystem, looked up once per thread.
TextureSystem::Perthread *thread_info() {
  thread_local TextureSystem::Perthread *info = texture_system()->get_perthread_info();
  return info;
}

std::atomic<bool> g_filtering{true};

TextureOpt::Wrap oiio_wrap(TextureWrap w) {
  switch (w) {
    case TextureWrap::black: return TextureOpt::WrapBlack;
    case TextureWrap::clamp: return TextureOpt::WrapClamp;
    case TextureWrap::repeat: return TextureOpt::WrapPeriodic;
    case TextureWrap::mirror: return TextureOpt::WrapMirror;
    case TextureWrap::metadata: return TextureOpt::WrapDefault;
  }
  return TextureOpt::WrapDefault;
}

int file_channels(TextureSystem *ts, TextureSystem::TextureHandle *h, std::string *error) {
  int channels = 0;
  if (!h || !ts->get_texture_info(h, thread_info(), 0, ustring("channels"), OIIO::TypeInt, &channels)) {
    *error = ts->geterror();
    if (error->empty()) *error = "cannot be read";
    return 0;
  }
  return channels;
}

}  // namespace

TextureWrap parse_texture_wrap(const std::string &name) {
  if (name == "black") return TextureWrap::black;
  if (name == "clamp") return TextureWrap::clamp;
  if (name == "repeat") return TextureWrap::repeat;
  if (name == "mirror") return TextureWrap::mirror;
  if (name == "metadata" || name == "useMetadata") return TextureWrap::metadata;
  throw std::invalid_argument("unknown texture wrap mode '" + name +
                              "' (expected black, clamp, repeat, mirror or metadata)");
}

TextureRef::TextureRef(std::string path, TextureWrap wrap_s, TextureWrap wrap_t)
    : path_(std::move(path)), wrap_s_(wrap_s), wrap_t_(wrap_t) {
  TextureSystem *ts = texture_system();
  const ustring name(path_);
  std::string error;
  const size_t marker = path_.find("<UDIM>");
  if (marker != std::string::npos) {
    // OIIO expands the pattern (inventory_udim); the tile of each file is read back from
    // its name, so the routing below does not depend on the inventory's order.
    udim_ = true;
    handle_ = ts->get_texture_handle(name, thread_info());
    std::vector<ustring> files;
    int nu = 0, nv = 0;
    if (handle_) ts->inventory_udim(static_cast<TextureSystem::TextureHandle *>(handle_), thread_info(), files, nu, nv);
    const std::string prefix = path_.substr(0, marker), suffix = path_.substr(marker + 6);
    struct Tile {
      int u, v;
      TextureSystem::TextureHandle *h;
    };
    std::vector<Tile> found;
    for (const ustring &f : files) {
      const std::string s = f.string();
      if (s.size() != prefix.size() + 4 + suffix.size() || s.compare(0, prefix.size(), prefix) != 0) continue;
      const int number = std::atoi(s.substr(prefix.size(), 4).c_str());
      if (number < 1001) continue;
      Tile tile{(number - 1001) % 10, (number - 1001) / 10, ts->get_texture_handle(f, thread_info())};
      const int c = file_channels(ts, tile.h, &error);
      if (c <= 0) {
        warn_once("UDIM tile " + s + ": " + error);
        continue;
      }
      channels_ = channels_ ? std::min(channels_, c) : c;
      found.push_back(tile);
      utiles_ = std::max(utiles_, tile.u + 1);
      vtiles_ = std::max(vtiles_, tile.v + 1);
    }
    tiles_.assign(size_t(utiles_) * size_t(vtiles_), nullptr);
    for (const Tile &t : found) tiles_[size_t(t.u) + size_t(t.v) * size_t(utiles_)] = t.h;
    readable_ = !found.empty();
    if (!readable_) warn_once("no UDIM tile can be read");
  } else {
    handle_ = ts->get_texture_handle(name, thread_info());
    channels_ = file_channels(ts, static_cast<TextureSystem::TextureHandle *>(handle_), &error);
    readable_ = channels_ > 0;
    if (!readable_) warn_once(error);
  }
}

void TextureRef::warn_once(const std::string &message) const {
  if (warned_.exchange(true)) return;
  std::fprintf(stderr, "tessera: texture '%s': %s; using the fallback\n", path_.c_str(), message.c_str());
}

bool TextureRef::lookup(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, float rgba[4],
                        bool anisotropic) const {
  if (!readable_ || !std::isfinite(s) || !std::isfinite(t)) return false;
  TextureSystem *ts = texture_system();
  auto *h = static_cast<TextureSystem::TextureHandle *>(handle_);
  TextureOpt opt;
  opt.swrap = oiio_wrap(wrap_s_);
  opt.twrap = oiio_wrap(wrap_t_);
  // Bilinear within a level, at most 8 probes along the footprint's major axis (OIIO's
  // defaults, smart bicubic and 32, cost twice the time of a textured render's lookups
  // for a difference a path tracer's pixel filter averages away; README).
  opt.interpmode = TextureOpt::InterpBilinear;
  opt.anisotropic = 8;
  if (!anisotropic) opt.mipmode = TextureOpt::MipModeTrilinear;
  if (udim_) {
    const float fu = std::floor(s), fv = std::floor(t);
    if (fu < 0 || fv < 0 || fu >= float(utiles_) || fv >= float(vtiles_)) return false;
    h = static_cast<TextureSystem::TextureHandle *>(tiles_[size_t(fu) + size_t(fv) * size_t(utiles_)]);
    if (!h) return false;
    s -= fu, t -= fv;
    // A tile's footprint stays on the tile.
    opt.swrap = opt.twrap = TextureOpt::WrapClamp;
  }
  if (!g_filtering.load(std::memory_order_relaxed)) {
    dsdx = dtdx = dsdy = dtdy = 0;
    opt.mipmode = TextureOpt::MipModeNoMIP;
    opt.interpmode = TextureOpt::InterpClosest;
  }
  const int n = std::min(channels_, 4);
  float v[4] = {0, 0, 0, 1};
  // OIIO's t runs down the image, USD's st up from its lower left.
  if (!ts->texture(h, thread_info(), opt, s, 1.0f - t, dsdx, -dtdx, dsdy, -dtdy, n, v)) {
    warn_once(ts->geterror());
    return false;
  }
  switch (n) {
    case 1: rgba[0] = rgba[1] = rgba[2] = v[0], rgba[3] = 1; break;
    case 2: rgba[0] = rgba[1] = rgba[2] = v[0], rgba[3] = v[1]; break;
    case 3: rgba[0] = v[0], rgba[1] = v[1], rgba[2] = v[2], rgba[3] = 1; break;
    default: rgba[0] = v[0], rgba[1] = v[1], rgba[2] = v[2], rgba[3] = v[3]; break;
  }
  return true;
}

void configure_textures(float max_memory_mb, bool filtering) {
  if (!(max_memory_mb > 0)) throw std::invalid_argument("the texture cache needs a positive size (MB)");
  texture_system()->attribute("max_memory_MB", max_memory_mb);
  g_filtering = filtering;
}

TextureStats texture_stats() {
  TextureSystem *ts = texture_system();
  OIIO::ImageCache *ic = ts->imagecache();
  TextureStats s;
  // The statistics' types differ (int or int64) between OIIO versions: ask for either.
  auto stat = [](auto *from, const char *name) {
    long long v64 = 0;
    if (from->getattribute(name, OIIO::TypeDesc::INT64, &v64)) return int64_t(v64);
    int v = 0;
    from->getattribute(name, OIIO::TypeInt, &v);
    return int64_t(v);
  };
  s.files_opened = stat(ic, "stat:unique_files");
  s.cache_memory_bytes = stat(ic, "stat:cache_memory_used");
  s.peak_tiles = stat(ic, "stat:tiles_peak");
  s.bytes_read = stat(ic, "stat:bytes_read");
  s.tile_lookups = stat(ic, "stat:find_tile_calls");
  s.tile_misses = stat(ic, "stat:find_tile_cache_misses");
  s.lookups = stat(ts, "stat:texture_queries");
  ic->getattribute("max_memory_MB", s.cache_memory_limit_mb);
  return s;
}

}  // namespace tessera
