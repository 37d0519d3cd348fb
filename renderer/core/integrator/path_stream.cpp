#include "integrator/path_stream.h"

#include <algorithm>
#include <climits>
#include <cstddef>
#include <cstring>
#include <memory>
#include <optional>
#include <vector>

#include "integrator/lane_lights.h"
#include "integrator/lane_materials.h"
#include "integrator/vertex.h"
#include "materials/lambert.h"
#include "materials/opaque_base.h"
#include "math/lanes.h"
#include "sampling/sobol.h"

namespace tessera {

namespace {

using lanes::F;
using lanes::Frame3;
using lanes::I;
using lanes::U;
using lanes::V3;
using lanes::kWidth;
using lanes::LaneMath;
static_assert(kWidth == Scene::kPacketSize);  // a lane is a ray of an Embree packet

// CameraModel::generate for a pinhole camera (is_pinhole()), lane by lane, into the rays
// of a packet (origin, direction, tnear and tfar).
void generate_pinhole(const CameraModel &camera, F x, F y, RTCRay16 &r) {
  const Camera &c = camera.camera();
  const Transform &xf = camera.transform();
  const F sx = x / float(camera.width()), sy = y / float(camera.height());
  const F fx = c.horizontal_aperture_offset + (sx - 0.5f) * c.horizontal_aperture;
  const F fy = c.vertical_aperture_offset + (0.5f - sy) * c.vertical_aperture;
  V3 d{fx, fy, lanes::splat(-c.focal_length)};
  d = d / lanes::length(d);
  const F inv_z = 1.0f / lanes::vmax(lanes::splat(1e-8f), -d.z);
  const F tmin = c.near * inv_z, tmax = c.far * inv_z;
  const Vec3 o = xf.point(Vec3(0));
  const V3 wd{xf.m[0][0] * d.x + xf.m[0][1] * d.y + xf.m[0][2] * d.z,
              xf.m[1][0] * d.x + xf.m[1][1] * d.y + xf.m[1][2] * d.z,
              xf.m[2][0] * d.x + xf.m[2][1] * d.y + xf.m[2][2] * d.z};
  const F scale = lanes::length(wd);
  const V3 dir = wd / scale;
  const F ray_tmin = tmin * scale, ray_tmax = tmax * scale;
  lanes::store(r.org_x, lanes::splat(o.x)), lanes::store(r.org_y, lanes::splat(o.y));
  lanes::store(r.org_z, lanes::splat(o.z));
  lanes::store(r.dir_x, dir.x), lanes::store(r.dir_y, dir.y), lanes::store(r.dir_z, dir.z);
  lanes::store(r.tnear, ray_tmin), lanes::store(r.tfar, ray_tmax);
}

// Finished samples wait here until every earlier sample of the block has finished: a
// pixel's samples must be summed in sample order. Issue stalls while the ring is full.
constexpr uint32_t kReorder = 256;

// Whether lane vertices may run at all: not with volumes (every segment is tracked), nor
// with more lights than LightGather's 32-bit word indices reach.
bool lanes_usable(const Scene &scene) {
  return scene.volumes().empty() && scene.lights().size() < size_t(INT32_MAX / LightGather::kWords);
}

// Whether a ray that meets nothing ends its path with nothing to add: no volume lies
// beyond, and every infinite light is a delta distant light (which rays never reach:
// DistantLight::radiance is 0 for them). Otherwise lane_misses() adds the emission.
bool misses_end_paths(const Scene &scene) {
  if (!scene.volumes().empty()) return false;
  for (uint32_t index : scene.infinite_lights()) {
    const LightInstance &l = scene.lights()[index];
    if (!(l.kind == LightKind::distant && l.delta)) return false;
  }
  return true;
}

// The lanes' paths, one vector per field: the part of PathState a lane vertex reads and
// writes. The rest (sampler, volume stream, emission and AOVs) stays in each lane's
// PathState, which also takes these fields while advance_path() runs on the lane. Each
// list names a field's type across the lanes, its LaneState member and its PathState
// member; LaneState and every copy between it and the PathStates are made from them.
// The ray to trace next (a new path's comes from its camera ray's packet).
#define TESSERA_LANE_RAY(X) X(V3, o, ray.o) X(V3, d, ray.d) X(F, tmin, ray.tmin) X(F, tmax, ray.tmax)
// What the vertices carry along the path.
#define TESSERA_LANE_VERTEX(X)                                                                                \
  X(V3, beta, beta) X(V3, beta_before, beta_before) X(V3, w_diffuse, w_diffuse) X(V3, w_specular, w_specular) \
  X(V3, prev_p, prev_p) X(F, bsdf_pdf, bsdf_pdf) X(I, depth, depth) X(I, delta_bounce, delta_bounce)          \
  X(I, passes_through_lights, passes_through_lights) X(F, cone_width, cone_width) X(F, cone_spread, cone_spread)
// PathSample's sums that lane vertices add to.
#define TESSERA_LANE_SUMS(X) X(V3, L, out.L) X(V3, direct, out.direct) X(V3, indirect, out.indirect)
#define TESSERA_LANE_FIELDS(X) TESSERA_LANE_RAY(X) TESSERA_LANE_VERTEX(X) TESSERA_LANE_SUMS(X)

struct LaneState {
#define TESSERA_DECLARE(type, member, field) type member;
  TESSERA_LANE_FIELDS(TESSERA_DECLARE)
#undef TESSERA_DECLARE
};

// A PathState field's value as a lane holds it: a bool as a mask lane (-1 or 0).
template <class T>
T lane_value(T x) {
  return x;
}
int32_t lane_value(bool b) { return b ? -1 : 0; }
// ... on every lane.
V3 splat_lane(Vec3 v) { return lanes::splat(v); }
F splat_lane(float v) { return lanes::splat(v); }
I splat_lane(int32_t v) { return I{} + v; }

// Lane i of state_ into PathState st, one field, and back (BlockStream's copies).
#define TESSERA_LOAD(type, member, field) st.field = lanes::lane(state_.member, i);
#define TESSERA_STORE(type, member, field) state_.member = lanes::with_lane(state_.member, i, lane_value(st.field));

class BlockStream {
 public:
  // A sample in flight or finished and waiting for its turn to be committed. Its
  // PathState lives here, in the ring, so that finishing moves nothing.
  struct Slot {
    std::optional<PathState> path;
    bool ready = false;
  };
  struct Seeds {
    uint32_t pixel = ~0U;
    std::optional<DimensionSeeds> seeds;
  };

  BlockStream(const Scene &scene, const CameraModel &camera, const PixelFilter &filter,
              const IntegratorSettings &settings, int samples, float frame, uint32_t seed, PixelBlock block,
              PixelSink &sink)
      : scene_(scene), camera_(camera), filter_(filter), settings_(settings), samples_(uint32_t(samples)),
        frame_(frame), seed_(seed), block_(block), sink_(sink),
        total_(uint32_t(block.width()) * uint32_t(block.y1 - block.y0) * uint32_t(samples)),
        initial_(scene, Ray{}, Sampler(0U, 0U), camera.pixel_cone()) {
    if (lanes_usable(scene))
      for (size_t m = 0; m < scene.material_count(); ++m) {
        const PreviewSurface &mat = scene.material(m);
        // OpenPBR materials are never lane work (their stand-in PreviewSurface is not theirs).
        const ShadingProgram *program = scene.program(uint32_t(m));
        lane_materials_.push_back(lane_material(mat, program) && !scene.openpbr(uint32_t(m)));
        shades_.push_back(lane_material_shades(mat, program));
        plain_base_.push_back(mat.use_vertex_color ? Vec3(1) : mat.diffuse_color);
        surfaces_.push_back(lane_surface(mat));
      }
    // Lanes not traced still hold a finite ray.
    state_.o = state_.d = lanes::splat(Vec3(0, 0, 1));
    state_.tmin = lanes::splat(0.0f);
    state_.tmax = lanes::splat(1.0f);
    Scene::prepare_packet(packet_.ray);
    Scene::prepare_packet(group_packet_.ray);
    Scene::prepare_packet(shadow_packet_);
  }

  uint64_t run() {
    for (;;) {
      const uint32_t fresh = refill();
      if (live_ == 0) break;
      if (const uint32_t traced = live_ & ~fresh) trace(traced);
      // Every live lane's hit is in packet_ now. A lane whose path ends here takes a new
      // sample at once (its camera ray's hit is known), so lane_vertex runs on full lanes.
      uint32_t together = 0;
      for (uint32_t pending = live_; pending; pending = refill()) together |= sort_hits(pending);
      if (together) lane_vertex(lanes::from_bits(together));
    }
    return nans_;
  }

 private:
  // Free lanes take the block's next samples; returns the lanes that did. Their camera
  // rays' hits are in packet_ already.
  uint32_t refill() {
    uint32_t fresh = 0, from_group = 0;  // from_group: fresh lanes of the current group
    lanes::for_each(~live_ & kAllLanes, [&](int i) {
      if (next_ == total_ || next_ - committed_ >= kReorder) return;
      if (next_ >= group_first_ + group_count_) {
        take_from_group(from_group);
        from_group = 0;
        trace_camera_group(next_);
      }
      issue(i);
      fresh |= 1U << i;
      from_group |= 1U << i;
    });
    take_from_group(from_group);
    if (fresh) start_paths(lanes::from_bits(fresh));
    return fresh;
  }

  // The lanes' rays into packet_, traced.
  void trace(uint32_t traced) {
    RTCRay16 &r = packet_.ray;
    store(r.org_x, r.org_y, r.org_z, state_.o);
    store(r.dir_x, r.dir_y, r.dir_z, state_.d);
    lanes::store(r.tnear, state_.tmin);
    // The fresh lanes' camera hits stay as take_from_group() put them.
    const I t = lanes::from_bits(traced);
    const U invalid = lanes::splat_u(RTC_INVALID_GEOMETRY_ID);
    lanes::store(r.tfar, lanes::select(t, state_.tmax, lanes::load(r.tfar)));
    lanes::store(packet_.hit.geomID, lanes::select(t, invalid, lanes::load(packet_.hit.geomID)));
    lanes::store(packet_.hit.instID[0], lanes::select(t, invalid, lanes::load(packet_.hit.instID[0])));
    // A lane still at depth 0 re-traces its camera ray past a light.
    scene_.intersect_lanes(packet_, traced, traced & lanes::bits(state_.depth == 0));
  }

  // The hits of the lanes in `hit_lanes`, read from packet_'s ids across the lanes:
  // returns the surface hits of lane materials, for lane_vertex. Misses that end their
  // paths end here; every other hit takes advance_path() on its lane.
  uint32_t sort_hits(uint32_t hit_lanes) {
    const U inst_id = lanes::load(packet_.hit.instID[0]);
    const uint32_t surface = hit_lanes & lanes::bits((I)(inst_id != RTC_INVALID_GEOMETRY_ID));
    uint32_t together = 0;
    if (!lane_materials_.empty())
      lanes::for_each(surface, [&](int i) {
        const InstanceView &view = scene_.instance_view(inst_id[i] - 1);
        if (lane_materials_[view.material_ids[packet_.hit.primID[i]]]) together |= 1U << i;
      });
    uint32_t scalar = hit_lanes & ~together;
    const I missed = (I)(lanes::load(packet_.hit.geomID) == RTC_INVALID_GEOMETRY_ID);
    if (misses_end_paths_) {
      // What advance_path() does with a miss when nothing lies beyond: the path ends.
      const uint32_t ended = scalar & lanes::bits(missed);
      lanes::for_each(ended, [&](int i) { finish(i); });
      scalar &= ~ended;
    }
    if (!lane_materials_.empty() && !scene_.area_lights().empty())
      scalar &= ~lane_light_hits(lanes::from_bits(scalar & ~surface) & ~missed);
    if (!lane_materials_.empty() && !misses_end_paths_) scalar &= ~lane_misses(lanes::from_bits(scalar) & missed);
    lanes::for_each(scalar, [&](int i) {
      load_path(i);
      const bool goes_on = advance_path(scene_, camera_, settings_, scene_.lane_hit(packet_, i), path(i));
      store_path(i);
      if (!goes_on) finish(i);
    });
    return together;
  }

  static constexpr uint32_t kAllLanes = (1U << kWidth) - 1;
  static void store(float *x, float *y, float *z, const V3 &v) {
    lanes::store(x, v.x), lanes::store(y, v.y), lanes::store(z, v.z);
  }

  // Lanes of `mask`: surface hits of lane materials (packet_ holds their hits).
  void lane_vertex(I mask);
  // Lanes of `hits`: rays that met an area light (packet_ holds their hits). Returns
  // those whose vertex it made, the hits of lane lights by BSDF-sampled rays.
  uint32_t lane_light_hits(I hits);
  // Lanes of `misses`: rays that met nothing. Adds the infinite lights' emission and
  // ends their paths (returns `misses` as bits).
  uint32_t lane_misses(I misses);

  // Dimension `dim` of each lane's sample: its scramble seeds hashed here, as
  // DimensionSeeds::hash does, which is cheaper across the lanes than the per-pixel cache
  // the scalar code looks them up in.
  DrawSeeds<LaneMath> lane_seeds(I dim) const { return hash_draw_seeds<LaneMath>(lane_pixel_seed_, (U)dim); }

  // Lane i's path, in its sample's ring slot (issue() never reuses a slot in flight).
  PathState &path(int i) { return *slots_[seq_[i] % kReorder].path; }

  // Lane i's fields of state_ into its PathState, and back.
  void load_path(int i) {
    PathState &st = path(i);
    TESSERA_LANE_FIELDS(TESSERA_LOAD)
  }
  void store_path(int i) {
    // with_lane: the vectors are read whole soon after.
    const PathState &st = path(i);
    TESSERA_LANE_FIELDS(TESSERA_STORE)
  }

  // record() on every lane of `m` but its emission AOV (bounce 0: lane_misses adds it).
  void record_lanes(I m, I bounce, V3 v) {
    const float clamp = settings_.clamp_indirect;
    if (clamp > 0) v = limit_indirect<LaneMath>(v, bounce >= 2, clamp);
    state_.L = lanes::select(m, state_.L + v, state_.L);
    state_.direct = lanes::select(m & (bounce == 1), state_.direct + v, state_.direct);
    state_.indirect = lanes::select(m & (bounce >= 2), state_.indirect + v, state_.indirect);
  }

  // Starts the block's next sample (of the current camera group) on lane `index`: its
  // PathState. take_from_group() and start_paths() then set its fields of state_.
  void issue(int index) {
    const uint32_t seq = next_++;
    const uint32_t pixel = seq / samples_, sample = seq % samples_;
    const int k = int(seq - group_first_);
    DimensionSeeds &seeds = seeds_for(pixel);
    Ray ray = Scene::packet_ray(group_packet_.ray, k);
    ray.tmax = group_tmax_[k];  // Embree put the hit's distance in tfar
    seq_[index] = seq;
    slots_[seq % kReorder].path.emplace(scene_, ray, Sampler(seeds, sample), camera_.pixel_cone());
    live_ |= 1U << index;
  }

  // The lanes of `fresh` (issued in lane order from the current camera group, whose
  // samples they took in order) take their camera rays, hits and sampler inputs from
  // the group's vectors: one permutation across the lanes per field, where lane-by-lane
  // writes would be read back as vectors (a store-forwarding stall per vector).
  void take_from_group(uint32_t fresh) {
    if (!fresh) return;
    const int first = int(next_ - group_first_) - __builtin_popcount(fresh);
    const I from = lanes::expand(fresh, lanes::lane_index() + first);  // the group lane each lane takes
    const I m = lanes::from_bits(fresh);
    auto take = [&](auto lane_value, auto group_value) {
      return lanes::select(m, lanes::permute(group_value, from), lane_value);
    };
    const RTCRay16 &g = group_packet_.ray;
    state_.o = {take(state_.o.x, lanes::load(g.org_x)), take(state_.o.y, lanes::load(g.org_y)), take(state_.o.z, lanes::load(g.org_z))};
    state_.d = {take(state_.d.x, lanes::load(g.dir_x)), take(state_.d.y, lanes::load(g.dir_y)), take(state_.d.z, lanes::load(g.dir_z))};
    state_.tmin = take(state_.tmin, lanes::load(g.tnear));
    state_.tmax = take(state_.tmax, group_tmax_);
    // The camera rays' hits, where a traced lane's would be.
    const RTCHit16 &h = group_packet_.hit;
    lanes::store(packet_.hit.geomID, take(lanes::load(packet_.hit.geomID), lanes::load(h.geomID)));
    lanes::store(packet_.hit.instID[0], take(lanes::load(packet_.hit.instID[0]), lanes::load(h.instID[0])));
    lanes::store(packet_.hit.primID, take(lanes::load(packet_.hit.primID), lanes::load(h.primID)));
    lanes::store(packet_.hit.u, take(lanes::load(packet_.hit.u), lanes::load(h.u)));
    lanes::store(packet_.hit.v, take(lanes::load(packet_.hit.v), lanes::load(h.v)));
    lanes::store(packet_.ray.tfar, take(lanes::load(packet_.ray.tfar), lanes::load(g.tfar)));
    lane_pixel_seed_ = lanes::select(m, lanes::splat_u(group_pixel_seed_), lane_pixel_seed_);
    lane_reversed_index_ = take(lane_reversed_index_, group_reversed_index_);
  }

  // A new path's state on the lanes of `fresh` (issued, rays set): PathState's initial
  // values, which store_path() would copy one lane at a time: initial_'s; prev_p
  // starts at the camera ray's origin.
  void start_paths(I fresh) {
#define TESSERA_START(type, member, field) \
  state_.member = lanes::select(fresh, splat_lane(lane_value(initial_.field)), state_.member);
    TESSERA_LANE_VERTEX(TESSERA_START) TESSERA_LANE_SUMS(TESSERA_START)
#undef TESSERA_START
    state_.prev_p = lanes::select(fresh, state_.o, state_.prev_p);
  }

  // The camera rays of samples first.. of one pixel, up to a packet of them, traced as
  // render.cpp's one-path-at-a-time loop traces them (a coherent packet of the same
  // samples): a ray that meets an edge exactly finds the same triangle either way.
  void trace_camera_group(uint32_t first) {
    const uint32_t pixel = first / samples_, s0 = first % samples_;
    const int px = block_.x0 + int(pixel % uint32_t(block_.width()));
    const int py = block_.y0 + int(pixel / uint32_t(block_.width()));
    group_first_ = first;
    group_count_ = std::min(uint32_t(kWidth), samples_ - s0);
    DimensionSeeds &seeds = seeds_for(pixel, px, py);
    group_pixel_seed_ = seeds.pixel_seed();
    group_reversed_index_ = lanes::reverse_bits((U)lanes::lane_index() + s0);  // as Sampler reverses its index
    if (camera_.is_pinhole()) {
      // generate_camera_ray's operations across the lanes.
      F ux, uy, x{}, y{};
      draw_2d<LaneMath>(group_reversed_index_, hash_draw_seeds<LaneMath>(lanes::splat_u(group_pixel_seed_), U{}), &ux,
                        &uy);
      for (int k = 0; k < kWidth; ++k) {
        const Vec2 offset = filter_.sample({ux[k], uy[k]});
        x = lanes::with_lane(x, k, offset.x);
        y = lanes::with_lane(y, k, offset.y);
      }
      generate_pinhole(camera_, (float(px) + 0.5f) + x, (float(py) + 0.5f) + y, group_packet_.ray);
    } else {
      for (uint32_t k = 0; k < group_count_; ++k)
        Scene::set_packet_ray(group_packet_.ray, int(k), generate_camera_ray(camera_, filter_, Sampler(seeds, s0 + k), px, py));
    }
    // Lanes past the pixel's last sample repeat the first ray, as intersect_packet's do.
    for (int k = int(group_count_); k < kWidth; ++k) Scene::set_packet_ray(group_packet_.ray, k, Scene::packet_ray(group_packet_.ray, 0));
    group_tmax_ = lanes::load(group_packet_.ray.tfar);  // Embree writes hits' t there
    scene_.intersect_coherent(group_packet_, int(group_count_), true);
  }

  // A pixel's scramble seeds, cached while its samples are in flight (pixels are issued
  // in order, so a ring of the last few suffices).
  DimensionSeeds &seeds_for(uint32_t pixel) { return *seeds_[pixel % kSeedSlots].seeds; }
  DimensionSeeds &seeds_for(uint32_t pixel, int px, int py) {
    Seeds &slot = seeds_[pixel % kSeedSlots];
    if (slot.pixel != pixel) {
      slot.seeds.emplace(Sampler::pixel_seed(uint32_t(px), uint32_t(py), frame_, seed_));
      slot.pixel = pixel;
    }
    return *slot.seeds;
  }

  void finish(int i) {
    Slot &slot = slots_[seq_[i] % kReorder];
    PathState &st = *slot.path;
    TESSERA_LANE_SUMS(TESSERA_LOAD)
    slot.ready = true;
    live_ &= ~(1U << i);
    while (committed_ < next_ && slots_[committed_ % kReorder].ready) commit(slots_[committed_ % kReorder]);
  }

  void commit(Slot &slot) {
    slot.ready = false;
    const PathSample &sample = slot.path->out;
    if (!is_finite(sample.L)) {
      ++nans_;
      acc_.add_invalid();
    } else {
      acc_.add(sample);
    }
    if (++committed_ % samples_ == 0) {
      const uint32_t pixel = committed_ / samples_ - 1;
      sink_.pixel(block_.x0 + int(pixel % uint32_t(block_.width())), block_.y0 + int(pixel / uint32_t(block_.width())),
                  acc_);
      acc_ = PixelAccumulator();
    }
  }

  // More pixels than can be in flight at once: kReorder samples span at most this many.
  static constexpr uint32_t kSeedSlots = kReorder + 2;

  const Scene &scene_;
  const CameraModel &camera_;
  const PixelFilter &filter_;
  const IntegratorSettings &settings_;
  const uint32_t samples_;
  const float frame_;
  const uint32_t seed_;
  const PixelBlock block_;
  PixelSink &sink_;
  const uint32_t total_;
  const PathState initial_;  // a path before its first vertex (its ray and sampler aside)
  uint32_t next_ = 0, committed_ = 0;
  uint64_t nans_ = 0;
  LaneState state_{};
  uint32_t live_ = 0;  // bit i: lane i holds a path
  uint32_t seq_[kWidth] = {};  // each lane's sample's place in the block's order
  // The lanes' rays, as Embree traces them, and after tracing what each live lane's ray
  // found (a new sample's camera ray hit copied in from group_packet_).
  alignas(64) RTCRayHit16 packet_;
  alignas(64) RTCRay16 shadow_packet_;
  U lane_pixel_seed_{}, lane_reversed_index_{};  // each lane's Sampler's, for its draws
  alignas(64) RTCRayHit16 group_packet_;  // the camera rays of a pixel's next samples
  F group_tmax_;  // their tfar before tracing
  uint32_t group_pixel_seed_ = 0;
  U group_reversed_index_{};  // their samples' reversed indices
  uint32_t group_first_ = 0, group_count_ = 0;
  Slot slots_[kReorder];
  Seeds seeds_[kSeedSlots];
  PixelAccumulator acc_;
  std::vector<uint8_t> lane_materials_;  // empty: no vertex goes through the lanes
  // Each material's base colour on a plain instance, whose mesh has no colours: a
  // displayColor material gets SurfacePoint's default vertex colour, 1.
  std::vector<Vec3> plain_base_;
  std::vector<LaneSurface> surfaces_;  // each material's, for its lane vertices
  std::vector<uint8_t> shades_;  // per material: its lane vertices take shade_lane
  const std::vector<int32_t> lane_lights_ = lane_lights(scene_);  // per light: 1 if the lanes sample it
  const bool misses_end_paths_ = misses_end_paths(scene_);
};

#undef TESSERA_LOAD
#undef TESSERA_STORE

// advance_path() for a surface vertex of a lane material, on every lane of `mask` at
// once. The arithmetic is advance_path's own templates (integrator/vertex.h, the Lambert
// lobe, the sampler's draws, the alias table) on lanes::LaneMath, so the same bits (the
// stream's test compares it with trace_path on every AOV); this function gathers the
// lanes' inputs and keeps their results. Light sampling other than of emissive
// triangles, and AOVs, go lane by lane through the scalar code.
void BlockStream::lane_vertex(I mask) {
  const IntegratorSettings &set = settings_;
  const AliasTable &table = scene_.light_table();
  const LightInstance *lights = scene_.lights().data();
  LaneState &S = state_;
  // The surface points. A hit on an identity instance of a mesh without per-corner data
  // (most of a flattened stage) is gathered here and interpolated across the lanes, as
  // Scene::surface_point computes it; any other hit takes surface_point itself.
  // Lanes are filled in registers (lanes::with_lane), not through memory.
  V3 corner0{}, corner1{}, corner2{}, normal{}, base{};
  V3 general_p{}, general_ng{};
  uint32_t general_lanes = 0, glossy_lanes = 0, specular_workflow_lanes = 0;
  uint32_t scalar_lanes = 0;  // shaded inputs the lanes' BSDF does not take: advance_path()
  // The glossy lanes' inputs (LaneSurface).
  V3 specular_color{};
  F metallic{}, ior{}, alpha{};
  lanes::for_each(mask, [&](int i) {
    const uint32_t triangle = packet_.hit.primID[i];
    const InstanceView &view = scene_.instance_view(packet_.hit.instID[0][i] - 1);
    const uint32_t material = view.material_ids[triangle];
    Vec3 base_color, n;
    const LaneSurface *surface = &surfaces_[material];
    LaneShading shaded;
    if (shades_[material]) {
      // A shading program or a `normal` input: the hit shaded as one path at a time
      // shades it (integrator/lane_materials.h), over the ray cone's footprint there.
      Ray ray;
      ray.d = lanes::lane(S.d, i);
      const Hit hit = scene_.lane_hit(packet_, i);
      const SurfacePoint sp = scene_.surface_point(ray, hit);
      const float cone = cone_width_at<ScalarMath>(S.cone_width[i], S.cone_spread[i], hit.t);
      if (!shade_lane(scene_, hit, sp, ray.d, cone, S.delta_bounce[i] != 0, &shaded)) {
        scalar_lanes |= 1U << i;
        return;
      }
      general_lanes |= 1U << i;
      general_p = lanes::with_lane(general_p, i, sp.p);
      general_ng = lanes::with_lane(general_ng, i, sp.ng);
      n = shaded.normal;
      base_color = shaded.base_color;
      surface = &shaded.surface;
    } else if (view.plain) {
      const uint32_t *corner = &view.triangles[3 * triangle];
      corner0 = lanes::with_lane(corner0, i, view.points[corner[0]]);
      corner1 = lanes::with_lane(corner1, i, view.points[corner[1]]);
      corner2 = lanes::with_lane(corner2, i, view.points[corner[2]]);
      n = view.flip ? -view.face_normals[triangle] : view.face_normals[triangle];
      base_color = plain_base_[material];
    } else {
      Ray ray;
      ray.d = lanes::lane(S.d, i);
      const SurfacePoint sp = scene_.surface_point(ray, scene_.lane_hit(packet_, i));
      general_lanes |= 1U << i;
      general_p = lanes::with_lane(general_p, i, sp.p);
      general_ng = lanes::with_lane(general_ng, i, sp.ng);
      n = sp.ns;
      const PreviewSurface &mat = scene_.material(material);
      base_color = mat.use_vertex_color ? sp.vertex_color : mat.diffuse_color;
    }
    // The shading normal (the geometric one on the gathered lanes).
    normal = lanes::with_lane(normal, i, n);
    base = lanes::with_lane(base, i, base_color);
    const LaneSurface &s = *surface;
    if (s.glossy) {
      glossy_lanes |= 1U << i;
      if (s.specular_workflow) specular_workflow_lanes |= 1U << i;
      specular_color = lanes::with_lane(specular_color, i, s.specular_color);
      metallic = lanes::with_lane(metallic, i, s.metallic);
      ior = lanes::with_lane(ior, i, s.ior);
      alpha = lanes::with_lane(alpha, i, s.alpha);
    }
  });
  if (scalar_lanes) {
    lanes::for_each(scalar_lanes, [&](int i) {
      load_path(i);
      const bool goes_on = advance_path(scene_, camera_, settings_, scene_.lane_hit(packet_, i), path(i));
      store_path(i);
      if (!goes_on) finish(i);
    });
    mask &= ~lanes::from_bits(scalar_lanes);
    if (!lanes::any(mask)) return;
  }
  const I depth = S.depth;
  S.depth = lanes::select(mask, depth + 1, S.depth);
  const V3 wo = -S.d;
  // The hits' barycentrics (what lane_hit() copies into a Hit's b1, b2).
  const F w1 = lanes::load(packet_.hit.u), w2 = lanes::load(packet_.hit.v), w0 = 1.0f - w1 - w2;
  const I general = lanes::from_bits(general_lanes);
  const V3 ns = normal;
  const V3 p = lanes::select(general, general_p, corner0 * w0 + corner1 * w1 + corner2 * w2);
  const V3 ng = lanes::select(general, general_ng, ns);
  V3 diffuse = lanes::select(mask, lanes::vmax(V3{}, lanes::vmin(lanes::splat(Vec3(1)), base)), V3{});
  // The glossy lanes' lobes (materials/opaque_base.h), set up where there are any.
  const I glossy = mask & lanes::from_bits(glossy_lanes);
  const bool any_glossy = lanes::any(glossy);
  const Frame3 frame = Frame3::from_normal(ns);
  const ShadingFrame<LaneMath> shading{frame, ng, frame.to_local(wo).z, lanes::dot(wo, ng)};
  std::optional<OpaqueBase<LaneMath>> lobes;
  V3 albedo = diffuse;
  if (any_glossy) {
    V3 glossy_diffuse, f0;
    preview_base<LaneMath>(base, lanes::from_bits(specular_workflow_lanes), specular_color, metallic, ior,
                           &glossy_diffuse, &f0);
    lobes.emplace(shading, wo, glossy_diffuse, f0, alpha, glossy);
    albedo = lanes::select(glossy, lobes->albedo(glossy), diffuse);
  }
  // The first vertex's AOVs. A Lambert lane's albedo is its clamped diffuse colour, as
  // PreviewSurfaceBsdf::albedo() gives for a plain Lambertian.
  if (!set.surface_aovs) {
    lanes::for_each(mask & (depth == 0), [&](int i) { record_coverage(path(i).out); });
  } else {
    lanes::for_each(mask & (depth == 0), [&](int i) {
      SurfacePoint sp;
      sp.p = lanes::lane(p, i);
      sp.ns = lanes::lane(ns, i);
      record_first_hit(path(i).out, camera_, sp, scene_.instance(packet_.hit.instID[0][i] - 1), lanes::lane(albedo, i));
    });
  }
  const I deepest = mask & (depth >= set.max_depth);
  if (lanes::any(deepest)) {
    lanes::for_each(deepest, [&](int i) { finish(i); });
    mask &= ~deepest;
    if (!lanes::any(mask)) return;
  }
  const V3 beta = S.beta;

  const I dim = int(kFirstPathDimension) + int(kDimensionsPerBounce) * depth;

  // Next-event estimation.
  if (!table.empty()) {
    F ux, uy;
    draw_2d<LaneMath>(lane_reversed_index_, lane_seeds(dim + 1), &ux, &uy);
    F pmf{}, pdf{}, dist{}, l_diffuse{}, l_specular{};
    V3 wi{}, Li{};
    I ok{}, delta{};
    const U chosen = table.sample<LaneMath>(ux, mask, &pmf, &ux);
    // The lane lights (integrator/lane_lights.h) across the lanes, the others lane by lane.
    const I in_lanes = mask & (lanes::gather(lane_lights_.data(), (I)chosen, mask) != 0);
    if (lanes::any(in_lanes)) {
      const LightGather light(lights, chosen, in_lanes);
      const LightSampleOf<LaneMath> s = sample_lane_lights(light, p, ux, uy);
      ok = s.ok, wi = s.wi, Li = s.Li, dist = s.dist, pdf = s.pdf, delta = s.delta;
    }
    lanes::for_each(mask & ~in_lanes, [&](int i) {
      LightSample ls;
      if (!scene_.sample_scene_light(chosen[i], lanes::lane(p, i), {ux[i], uy[i]}, &ls)) return;
      ok = lanes::with_lane(ok, i, -1);
      wi = lanes::with_lane(wi, i, ls.wi);
      Li = lanes::with_lane(Li, i, ls.Li);
      dist = lanes::with_lane(dist, i, ls.dist);
      pdf = lanes::with_lane(pdf, i, ls.pdf);
      delta = lanes::with_lane(delta, i, ls.delta ? -1 : 0);
    });
    // The lights' diffuse and specular multipliers.
    const LightGather light(lights, chosen, mask);
    l_diffuse = light.field(offsetof(LightInstance, diffuse));
    l_specular = light.field(offsetof(LightInstance, specular));
    ok &= mask & (pdf > 0) & ~lanes::is_black(Li);
    F bsdf_pdf;
    V3 f_lit = lambert_eval<LaneMath>(shading, diffuse, wi, &bsdf_pdf).lit(l_diffuse, l_specular);
    if (any_glossy) {
      F glossy_pdf;
      const V3 f_glossy = lobes->eval(wi, &glossy_pdf, glossy & ok).lit(l_diffuse, l_specular);
      f_lit = lanes::select(glossy, f_glossy, f_lit);
      bsdf_pdf = lanes::select(glossy, glossy_pdf, bsdf_pdf);
    }
    ok &= ~lanes::is_black(f_lit);
    if (lanes::any(ok)) {
      const V3 o = offset_origin<LaneMath>(p, ng, wi);
      const F tmax = shadow_ray_tmax<LaneMath>(p, wi, dist, o);
      // Lanes not traced get a finite ray too.
      RTCRay16 &r = shadow_packet_;
      store(r.org_x, r.org_y, r.org_z, lanes::select(ok, o, V3{}));
      store(r.dir_x, r.dir_y, r.dir_z, lanes::select(ok, wi, lanes::splat(Vec3(0, 0, 1))));
      lanes::store(r.tnear, lanes::splat(0.0f));
      lanes::store(r.tfar, lanes::select(ok, tmax, lanes::splat(0.0f)));
      scene_.occluded_lanes(r, lanes::bits(ok));
      const I unblocked = ok & ~(lanes::load(r.tfar) < 0);
      // Lanes run without volumes: nothing attenuates the shadow ray.
      const V3 T = lanes::splat(Vec3(1));
      record_lanes(unblocked, depth + 1,
                   light_sample_contribution<LaneMath>(beta, f_lit, Li, T, pmf, pdf, delta, bsdf_pdf));
    }
  }

  // The BSDF's sample; a lone Lambert lobe draws no lobe choice.
  F ux, uy;
  draw_2d<LaneMath>(lane_reversed_index_, lane_seeds(dim + 3), &ux, &uy);
  BsdfSampleOf<LaneMath> bs;
  I sampled = lambert_sample<LaneMath>(shading, diffuse, ux, uy, &bs);
  if (any_glossy) {
    const F u_lobe = draw_1d<LaneMath>(lane_reversed_index_, lane_seeds(dim + 2));
    BsdfSampleOf<LaneMath> gs;
    const I glossy_sampled = lobes->sample(u_lobe, ux, uy, &gs, glossy);
    sampled = lanes::select(glossy, glossy_sampled, sampled);
    bs.wi = lanes::select(glossy, gs.wi, bs.wi);
    bs.weight_diffuse = lanes::select(glossy, gs.weight_diffuse, bs.weight_diffuse);
    bs.weight_specular = lanes::select(glossy, gs.weight_specular, bs.weight_specular);
    bs.pdf = lanes::select(glossy, gs.pdf, bs.pdf);
    bs.delta = lanes::select(glossy, gs.delta, bs.delta);
  }
  I alive = mask & sampled;
  const V3 weight = bs.weight();
  alive &= ~lanes::is_black(weight) & lanes::is_finite(weight);
  V3 beta_before = beta;
  V3 beta_after = beta * weight;
  const I roulette = alive & (depth + 1 >= set.roulette_depth);
  if (lanes::any(roulette)) {
    V3 beta_kept = beta_after, beta_before_kept = beta_before;
    const F u = draw_1d<LaneMath>(lane_reversed_index_, lane_seeds(dim + 4));
    alive &= ~(roulette & ends_by_roulette<LaneMath>(u, &beta_kept, &beta_before_kept));
    beta_after = lanes::select(roulette, beta_kept, beta_after);
    beta_before = lanes::select(roulette, beta_before_kept, beta_before);
  }
  // The lanes that go on; the others end here.
  S.beta = lanes::select(alive, beta_after, S.beta);
  S.beta_before = lanes::select(alive, beta_before, S.beta_before);
  S.w_diffuse = lanes::select(alive, bs.weight_diffuse, S.w_diffuse);
  S.w_specular = lanes::select(alive, bs.weight_specular, S.w_specular);
  S.delta_bounce = lanes::select(alive, bs.delta, S.delta_bounce);
  S.bsdf_pdf = lanes::select(alive, bs.pdf, S.bsdf_pdf);
  S.prev_p = lanes::select(alive, p, S.prev_p);
  // The ray cone, as advance_path carries it (integrator/vertex.h).
  const F cone_width = cone_width_at<LaneMath>(S.cone_width, S.cone_spread, lanes::load(packet_.ray.tfar));
  S.cone_width = lanes::select(alive, cone_width, S.cone_width);
  S.cone_spread = lanes::select(alive, cone_spread_after_bounce<LaneMath>(S.cone_spread, bs.pdf, bs.delta), S.cone_spread);
  S.o = lanes::select(alive, offset_origin<LaneMath>(p, ng, bs.wi), S.o);
  S.d = lanes::select(alive, bs.wi, S.d);
  S.tmin = lanes::select(alive, lanes::splat(0.0f), S.tmin);
  S.tmax = lanes::select(alive, lanes::splat(kInf), S.tmax);
  // PathState's segment_weight stays 1 without volumes, and lanes run only without them.
  S.passes_through_lights = lanes::select(alive, I{}, S.passes_through_lights);
  lanes::for_each(mask & ~alive, [&](int i) { finish(i); });
}

// advance_path() for a BSDF-sampled ray that met an area light, on the lanes of `hits`
// whose light is a lane light (integrator/lane_lights.h) past the first vertex: the
// emission found, weighed by MIS against having sampled the light (the same templates,
// so the same bits), then the ray goes on from just behind the light, which casts no
// shadow. The other lanes are left to advance_path().
uint32_t BlockStream::lane_light_hits(I hits) {
  LaneState &S = state_;
  I m = hits & (S.depth > 0);
  if (!lanes::any(m)) return 0;
  const U index = (U)lanes::gather(reinterpret_cast<const int32_t *>(scene_.area_lights().data()),
                                   (I)lanes::load(packet_.hit.primID), m);
  m &= lanes::gather(lane_lights_.data(), (I)index, m) != 0;
  if (!lanes::any(m)) return 0;
  const LightGather light(scene_.lights().data(), index, m);
  const F t = lanes::load(packet_.ray.tfar);
  const V3 Le = lane_light_radiance(light, S.d);
  const F light_pdf = scene_.light_table().pmf<LaneMath>(index, m) * lane_light_pdf(light, S.prev_p, S.d, t);
  const F w = lanes::select(S.delta_bounce, lanes::splat(1.0f), power_heuristic<LaneMath>(S.bsdf_pdf, light_pdf));
  const V3 weight = S.beta_before * (S.w_diffuse * light.field(offsetof(LightInstance, diffuse)) +
                                     S.w_specular * light.field(offsetof(LightInstance, specular)));
  record_lanes(m & ~lanes::is_black(Le), S.depth, weight * Le * w);
  S.passes_through_lights = lanes::select(m, S.passes_through_lights + 1, S.passes_through_lights);
  S.tmin = lanes::select(m, t * (1 + 1e-5f) + 1e-6f, S.tmin);
  lanes::for_each(m & (S.passes_through_lights > 16), [&](int i) { finish(i); });
  return lanes::bits(m);
}

// advance_path() for rays that met nothing (lanes run without volumes, so nothing lies
// beyond): each infinite light's emission along the ray (a dome's, a distant light's
// cone: integrator/lane_lights.h), weighed past the first vertex by MIS against having
// sampled that light, added in advance_path's order of the lights; then the path ends.
// A camera ray sees the lights visible to the camera, into its emission AOV too.
uint32_t BlockStream::lane_misses(I misses) {
  LaneState &S = state_;
  if (!lanes::any(misses)) return 0;
  const I camera = misses & (S.depth == 0);
  for (uint32_t index : scene_.infinite_lights()) {
    const LightInstance &l = scene_.lights()[index];
    const I m = l.camera_visible ? misses : misses & ~camera;
    if (!lanes::any(m)) continue;
    F pdf;
    const V3 Le = lane_infinite_light(l, m, S.d, &pdf);
    const F light_pdf = scene_.light_table().pmf(index) * pdf;
    const F w =
        lanes::select(S.delta_bounce | camera, lanes::splat(1.0f), power_heuristic<LaneMath>(S.bsdf_pdf, light_pdf));
    const V3 lit_by = S.w_diffuse * lanes::splat(l.diffuse) + S.w_specular * lanes::splat(l.specular);
    const V3 weight = lanes::select(camera, S.beta, S.beta_before * lit_by);
    const I lit = m & ~lanes::is_black(Le);
    const V3 v = weight * Le * w;
    record_lanes(lit, S.depth, v);
    lanes::for_each(lit & camera, [&](int i) { path(i).out.emission += lanes::lane(v, i); });
  }
  lanes::for_each(misses, [&](int i) { finish(i); });
  return lanes::bits(misses);
}

}  // namespace

bool stream_has_lane_work(const Scene &scene) {
  if (!lanes_usable(scene)) return false;
  for (size_t m = 0; m < scene.material_count(); ++m)
    if (lane_material(scene.material(m), scene.program(uint32_t(m))) && !scene.openpbr(uint32_t(m))) return true;
  return false;
}

uint64_t render_block_stream(const Scene &scene, const CameraModel &camera, const PixelFilter &filter,
                             const IntegratorSettings &settings, int samples, float frame, uint32_t seed,
                             PixelBlock block, PixelSink &sink) {
  auto stream = std::make_unique<BlockStream>(scene, camera, filter, settings, samples, frame, seed, block, sink);
  return stream->run();
}

}  // namespace tessera
