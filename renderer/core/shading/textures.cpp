#include "shading/textures.h"

#include <OpenImageIO/imagecache.h>
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/texture.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>
#include <tuple>
#include <stdexcept>

#include "shading/texture_resident.h"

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
std::atomic<float> g_cache_limit_mb{1024.0f};
std::atomic<int64_t> g_resident_bytes{0}, g_resident_count{0};
// Residents take at most a quarter of the cache limit together, a file at most half of that
// (128 MB of the default 1 GB: a 4K RGB half map, a 4K RGBA 8-bit one).
constexpr double kResidentShare = 0.25, kResidentFileShare = 0.5;

// Lookups of resident textures, counted per thread (no shared cache line on the hot path)
// and summed by texture_stats. Counters outlive their threads.
struct LookupCounter {
  std::atomic<int64_t> n{0};
};
std::mutex g_counters_mutex;
std::vector<std::shared_ptr<LookupCounter>> g_counters;
LookupCounter &lookup_counter() {
  thread_local std::shared_ptr<LookupCounter> counter = [] {
    auto c = std::make_shared<LookupCounter>();
    std::lock_guard<std::mutex> lock(g_counters_mutex);
    g_counters.push_back(c);
    return c;
  }();
  return *counter;
}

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

bool resident_wrap(TextureOpt::Wrap w, ResidentTexture::Wrap *out) {
  switch (w) {
    case TextureOpt::WrapBlack: *out = ResidentTexture::Wrap::black; return true;
    case TextureOpt::WrapClamp: *out = ResidentTexture::Wrap::clamp; return true;
    case TextureOpt::WrapPeriodic:
    case TextureOpt::WrapPeriodicPow2: *out = ResidentTexture::Wrap::periodic; return true;
    case TextureOpt::WrapMirror: *out = ResidentTexture::Wrap::mirror; return true;
    default: return false;
  }
}

// The resident format of a file's texels: its own where the TextureSystem keeps tiles in
// it (8-bit, 16-bit, half, float), else float (the cache converts other types to float).
bool native_format(OIIO::TypeDesc type, ResidentTexture::Format *out) {
  switch (type.basetype) {
    case OIIO::TypeDesc::UINT8: *out = ResidentTexture::Format::u8; return true;
    case OIIO::TypeDesc::UINT16: *out = ResidentTexture::Format::u16; return true;
    case OIIO::TypeDesc::HALF: *out = ResidentTexture::Format::f16; return true;
    case OIIO::TypeDesc::FLOAT: *out = ResidentTexture::Format::f32; return true;
    default: *out = ResidentTexture::Format::f32; return false;
  }
}

OIIO::TypeDesc oiio_type(ResidentTexture::Format f) {
  switch (f) {
    case ResidentTexture::Format::u8: return OIIO::TypeDesc::UINT8;
    case ResidentTexture::Format::u16: return OIIO::TypeDesc::UINT16;
    case ResidentTexture::Format::f16: return OIIO::TypeDesc::HALF;
    case ResidentTexture::Format::f32: return OIIO::TypeDesc::FLOAT;
  }
  return OIIO::TypeDesc::FLOAT;
}

// TESSERA_TEXTURE_RESIDENT=0 sends every file through the TextureSystem (a comparison:
// bench/textured.py, docs/textures.md). Read when a file is opened.
bool resident_allowed() {
  const char *v = std::getenv("TESSERA_TEXTURE_RESIDENT");
  if (!v) return true;
  const std::string s(v);
  return !(s == "0" || s == "off" || s == "false" || s == "no");
}

// The levels read straight from the file, when the file holds every level the cache
// shows (a .tx from maketx): no tile passes through the cache, so a resident file never
// takes tile-cache memory. Each level is converted into the format kept, as the cache
// converts its tiles (the cache keeps a file in the format of its first level; maketx
// may write a half image's smaller levels as float). False: read them from the cache.
bool read_levels_from_file(const std::string &path, int nlevels, int channels, ResidentTexture::Format format,
                           std::vector<ResidentTexture::Level> *levels) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) {
    (void)OIIO::geterror();
    return false;
  }
  for (int m = 0; m < nlevels; ++m) {
    OIIO::ImageSpec spec;
    ResidentTexture::Level &l = (*levels)[size_t(m)];
    if (!in->seek_subimage(0, m, spec) || spec.width != l.width || spec.height != l.height || spec.depth != 1 ||
        spec.nchannels < channels || !in->read_image(0, m, 0, channels, oiio_type(format), l.texels.data())) {
      (void)in->geterror();
      return false;
    }
  }
  return true;
}

// The file's MIP pyramid held in memory in its own precision, when it is a plain 2-D image
// whose pyramid fits the resident budget; else null (the TextureSystem samples it).
std::shared_ptr<const ResidentTexture> make_resident(TextureSystem *ts, const ustring &name, int channels,
                                                     TextureOpt::Wrap wrap_s, TextureOpt::Wrap wrap_t) {
  OIIO::ImageCache *ic = ts->imagecache();
  int nlevels = 0;
  if (channels < 1 || !ic->get_image_info(name, 0, 0, ustring("miplevels"), OIIO::TypeInt, &nlevels) ||
      nlevels < 1)
    return nullptr;
  const OIIO::ImageSpec *spec0 = ic->imagespec(name, 0, 0);
  if (!spec0 || spec0->depth != 1 || spec0->get_int_attribute("oiio:sampleborder", 0) != 0) return nullptr;
  if (wrap_s == TextureOpt::WrapDefault || wrap_t == TextureOpt::WrapDefault) {
    // useMetadata: the file's own modes (none written: left to the TextureSystem).
    const std::string modes = spec0->get_string_attribute("wrapmodes");
    if (modes.empty()) return nullptr;
    TextureOpt::Wrap fs = TextureOpt::WrapDefault, ft = TextureOpt::WrapDefault;
    TextureOpt::parse_wrapmodes(modes.c_str(), fs, ft);
    if (wrap_s == TextureOpt::WrapDefault) wrap_s = fs;
    if (wrap_t == TextureOpt::WrapDefault) wrap_t = ft;
  }
  ResidentTexture::Wrap ws, wt;
  if (!resident_wrap(wrap_s, &ws) || !resident_wrap(wrap_t, &wt)) return nullptr;
  ResidentTexture::Format format;
  const bool native = native_format(spec0->format, &format);
  std::vector<ResidentTexture::Level> levels(static_cast<size_t>(nlevels));
  int64_t bytes = 0;
  for (int m = 0; m < nlevels; ++m) {
    const OIIO::ImageSpec *spec = ic->imagespec(name, 0, m);
    // Data window = full window at the origin: st covers exactly the stored texels.
    if (!spec || spec->x != 0 || spec->y != 0 || spec->full_x != 0 || spec->full_y != 0 ||
        spec->full_width != spec->width || spec->full_height != spec->height || spec->width < 1 || spec->height < 1)
      return nullptr;
    levels[size_t(m)].width = spec->width, levels[size_t(m)].height = spec->height;
    bytes += int64_t(spec->width) * spec->height * channels * int64_t(ResidentTexture::element_size(format));
  }
  const int64_t budget = int64_t(double(g_cache_limit_mb.load()) * kResidentShare * double(1 << 20));
  const int64_t file_max = int64_t(double(budget) * kResidentFileShare);
  if (bytes > file_max || g_resident_bytes.fetch_add(bytes) + bytes > budget) {
    if (bytes <= file_max) g_resident_bytes.fetch_sub(bytes);
    return nullptr;
  }
  for (ResidentTexture::Level &l : levels)
    l.texels.resize(ResidentTexture::level_bytes(l.width, l.height, channels, format));
  bool read = native && read_levels_from_file(name.string(), nlevels, channels, format, &levels);
  for (int m = 0; !read && m < nlevels; ++m) {
    ResidentTexture::Level &l = levels[size_t(m)];
    if (!ic->get_pixels(name, 0, m, 0, l.width, 0, l.height, 0, 1, 0, channels, oiio_type(format),
                        l.texels.data())) {
      (void)ic->geterror();
      g_resident_bytes.fetch_sub(bytes);
      return nullptr;
    }
  }
  g_resident_count.fetch_add(1);
  // The budget is given back when the last program using the file is gone.
  return std::shared_ptr<const ResidentTexture>(new ResidentTexture(std::move(levels), channels, format, ws, wt),
                                                [bytes](const ResidentTexture *r) {
                                                  g_resident_bytes.fetch_sub(bytes);
                                                  g_resident_count.fetch_sub(1);
                                                  delete r;
                                                });
}

// One copy per file, channel count and wrap modes, shared by every program that reads it.
std::shared_ptr<const ResidentTexture> load_resident(TextureSystem *ts, const ustring &name, int channels,
                                                     TextureOpt::Wrap wrap_s, TextureOpt::Wrap wrap_t) {
  if (!resident_allowed()) return nullptr;
  static std::mutex mutex;
  static std::map<std::tuple<std::string, int, int, int>, std::weak_ptr<const ResidentTexture>> loaded;
  std::lock_guard<std::mutex> lock(mutex);
  const auto key = std::make_tuple(name.string(), channels, int(wrap_s), int(wrap_t));
  if (auto held = loaded[key].lock()) return held;
  auto made = make_resident(ts, name, channels, wrap_s, wrap_t);
  if (made) loaded[key] = made;
  return made;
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
    std::vector<ustring> found_names;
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
      found_names.push_back(f);
      utiles_ = std::max(utiles_, tile.u + 1);
      vtiles_ = std::max(vtiles_, tile.v + 1);
    }
    tiles_.assign(size_t(utiles_) * size_t(vtiles_), nullptr);
    resident_tiles_.assign(tiles_.size(), nullptr);
    for (size_t k = 0; k < found.size(); ++k) {
      const Tile &t = found[k];
      const size_t at = size_t(t.u) + size_t(t.v) * size_t(utiles_);
      tiles_[at] = t.h;
      // A tile's footprint stays on the tile (lookup).
      resident_tiles_[at] = load_resident(ts, found_names[k], std::min(channels_, 4), TextureOpt::WrapClamp,
                                          TextureOpt::WrapClamp);
    }
    readable_ = !found.empty();
    if (!readable_) warn_once("no UDIM tile can be read");
  } else {
    handle_ = ts->get_texture_handle(name, thread_info());
    channels_ = file_channels(ts, static_cast<TextureSystem::TextureHandle *>(handle_), &error);
    readable_ = channels_ > 0;
    if (!readable_) warn_once(error);
    if (readable_) resident_ = load_resident(ts, name, std::min(channels_, 4), oiio_wrap(wrap_s_), oiio_wrap(wrap_t_));
  }
}

void TextureRef::warn_once(const std::string &message) const {
  if (warned_.exchange(true)) return;
  std::fprintf(stderr, "tessera: texture '%s': %s; using the fallback\n", path_.c_str(), message.c_str());
}

bool TextureRef::lookup(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, float rgba[4],
                        bool anisotropic) const {
  if (!readable_ || !std::isfinite(s) || !std::isfinite(t)) return false;
  const int n = std::min(channels_, 4);
  float v[4] = {0, 0, 0, 1};
  const ResidentTexture *resident = resident_.get();
  if (udim_) {
    const float fu = std::floor(s), fv = std::floor(t);
    if (fu < 0 || fv < 0 || fu >= float(utiles_) || fv >= float(vtiles_)) return false;
    const size_t at = size_t(fu) + size_t(fv) * size_t(utiles_);
    if (!tiles_[at]) return false;
    resident = resident_tiles_[at].get();
    if (resident) s -= fu, t -= fv;
  }
  if (resident) {
    // OIIO's t runs down the image, USD's st up from its lower left.
    resident->lookup(s, 1.0f - t, dsdx, -dtdx, dsdy, -dtdy, anisotropic, !g_filtering.load(std::memory_order_relaxed),
                     v);
    LookupCounter &c = lookup_counter();
    c.n.store(c.n.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  } else if (!lookup_system(s, t, dsdx, dtdx, dsdy, dtdy, anisotropic, n, v)) {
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

bool TextureRef::lookup_system(float s, float t, float dsdx, float dtdx, float dsdy, float dtdy, bool anisotropic,
                               int n, float v[4]) const {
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
  // OIIO's t runs down the image, USD's st up from its lower left.
  if (!ts->texture(h, thread_info(), opt, s, 1.0f - t, dsdx, -dtdx, dsdy, -dtdy, n, v)) {
    warn_once(ts->geterror());
    return false;
  }
  return true;
}

void configure_textures(float max_memory_mb, bool filtering) {
  if (!(max_memory_mb > 0)) throw std::invalid_argument("the texture cache needs a positive size (MB)");
  texture_system()->attribute("max_memory_MB", max_memory_mb);
  g_cache_limit_mb = max_memory_mb;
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
  {
    std::lock_guard<std::mutex> lock(g_counters_mutex);
    for (const auto &c : g_counters) s.lookups += c->n.load(std::memory_order_relaxed);
  }
  s.resident_textures = g_resident_count.load();
  s.resident_bytes = g_resident_bytes.load();
  ic->getattribute("max_memory_MB", s.cache_memory_limit_mb);
  return s;
}

}  // namespace tessera
