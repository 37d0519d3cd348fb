#include "volumes/volume.h"

#include <algorithm>
#include <cmath>

namespace tessera {

namespace {

// Composes USD row-vector matrices: first a, then b.
void compose(const double *a, const double *b, double *out) {
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) {
      double s = 0;
      for (int k = 0; k < 4; ++k) s += a[r * 4 + k] * b[k * 4 + c];
      out[r * 4 + c] = s;
    }
}

bool clip_to_box(Vec3 o, Vec3 d, Vec3 lo, Vec3 hi, float *t0, float *t1) {
  for (int a = 0; a < 3; ++a) {
    float inv = 1 / d[a];
    float tn = (lo[a] - o[a]) * inv, tf = (hi[a] - o[a]) * inv;
    if (tn > tf) std::swap(tn, tf);
    if (std::isnan(tn)) tn = -kInf;  // ray parallel to the slab and inside it
    if (std::isnan(tf)) tf = kInf;
    *t0 = std::max(*t0, tn);
    *t1 = std::min(*t1, tf);
  }
  return *t0 < *t1;
}

}  // namespace

Vec3 BlackbodyTable::lookup(float kelvin) const {
  if (rgb.empty() || !(kelvin > 0)) return Vec3(0);
  float f = kelvin / max_kelvin * float(rgb.size() - 1);
  if (f >= float(rgb.size() - 1)) return rgb.back();
  int i = int(f);
  float t = f - float(i);
  return rgb[i] * (1 - t) + rgb[i + 1] * t;
}

void VolumeInstance::set_transform(const double *l2w) {
  local_to_world_ = Transform::from_usd(l2w);
  const std::shared_ptr<VolumeGrid> *grids[4] = {&density, &temperature, &emission, &color};
  for (int g = 0; g < 4; ++g) {
    if (!*grids[g]) continue;
    double m[16];
    compose((*grids[g])->index_to_local(), l2w, m);
    index_to_world_[g] = Transform::from_usd(m);
  }
  if (empty()) {
    world_lo_ = Vec3(kInf);
    world_hi_ = Vec3(-kInf);
    return;
  }
  Vec3 lo = box_lo, hi = box_hi;
  if (density) density->local_bounds(&lo, &hi);
  Vec3 wl(kInf), wh(-kInf);
  for (int c = 0; c < 8; ++c) {
    Vec3 p((c & 1) ? hi.x : lo.x, (c & 2) ? hi.y : lo.y, (c & 4) ? hi.z : lo.z);
    Vec3 w = local_to_world_.point(p);
    wl = vmin(wl, w);
    wh = vmax(wh, w);
  }
  world_lo_ = wl;
  world_hi_ = wh;
}

MediumCoefficients VolumeInstance::at(Vec3 p, const BlackbodyTable &bb) const {
  MediumCoefficients c;
  float d;
  if (density) {
    d = std::max(0.0f, density->sample_float(index_to_world_[0].inverse_point(p)));
  } else {
    Vec3 q = local_to_world_.inverse_point(p);
    d = (q.x >= box_lo.x && q.y >= box_lo.y && q.z >= box_lo.z && q.x <= box_hi.x && q.y <= box_hi.y &&
         q.z <= box_hi.z)
            ? 1.0f
            : 0.0f;
  }
  d *= shader.density;
  if (d <= 0) return c;
  Vec3 scatter = shader.scattering;
  if (color) {
    Vec3 cd = color->sample_vec3(index_to_world_[3].inverse_point(p));
    scatter = scatter * vmin(Vec3(1), vmax(Vec3(0), cd));  // stays under the majorant
  }
  c.sigma_s = scatter * d;
  c.sigma_a = shader.absorption * d;
  if (!is_black(c.sigma_a)) {
    Vec3 Le = shader.emission;
    if (emission) Le = Le * std::max(0.0f, emission->sample_float(index_to_world_[2].inverse_point(p)));
    if (temperature && shader.blackbody > 0) {
      float kelvin = temperature->sample_float(index_to_world_[1].inverse_point(p)) * shader.temperature_scale;
      Le += bb.lookup(kelvin) * shader.blackbody;
    }
    c.emitted = c.sigma_a * Le;
  }
  return c;
}

bool VolumeInstance::overlaps(Vec3 o, Vec3 d, float tmin, float tmax) const {
  if (!(max_sigma_t_per_density() > 0)) return false;
  return clip_to_box(o, d, world_lo_, world_hi_, &tmin, &tmax);
}

void VolumeInstance::majorant_segments(Vec3 o, Vec3 d, float tmin, float tmax,
                                       std::vector<MajorantSegment> &out) const {
  MajorantIterator it(*this, o, d, tmin, tmax);
  MajorantSegment seg;
  while (it.next(&seg)) out.push_back(seg);
}

MajorantIterator::MajorantIterator(const VolumeInstance &v, Vec3 o, Vec3 d, float tmin, float tmax) {
  per_density_ = v.max_sigma_t_per_density();
  if (!(per_density_ > 0)) return;
  float t0 = tmin, t1 = tmax;
  if (!clip_to_box(o, d, v.world_lo_, v.world_hi_, &t0, &t1)) return;
  if (!v.density) {
    // Constant density in a box: one segment over the box (in local space).
    Vec3 lo = v.local_to_world_.inverse_point(o), ld = v.local_to_world_.inverse_vector(d);
    if (!clip_to_box(lo, ld, v.box_lo, v.box_hi, &t0, &t1)) return;
    box_ = {t0, t1, per_density_};
    box_pending_ = true;
    done_ = false;
    return;
  }
  // DDA through the blocks, in block coordinates (an affine map keeps the ray's t).
  const VolumeGrid &g = *v.density;
  grid_ = &g;
  const Transform &xf = v.index_to_world_[0];
  const float B = float(VolumeGrid::kBlock);
  // Index position p lies in block floor((p - origin) / B); a voxel v reaches positions
  // in (v-1, v+1), whose blocks build_majorant counted it in.
  Vec3 oi = xf.inverse_point(o), di = xf.inverse_vector(d);
  Vec3 ob((oi.x - g.block_origin[0]) / B, (oi.y - g.block_origin[1]) / B, (oi.z - g.block_origin[2]) / B);
  Vec3 db(di.x / B, di.y / B, di.z / B);
  Vec3 hi(float(g.block_dims[0]), float(g.block_dims[1]), float(g.block_dims[2]));
  if (!clip_to_box(ob, db, Vec3(0), hi, &t0, &t1)) return;
  Vec3 p = ob + db * t0;
  for (int a = 0; a < 3; ++a) {
    cell_[a] = std::clamp(int(std::floor(p[a])), 0, g.block_dims[a] - 1);
    if (db[a] > 0) {
      step_[a] = 1;
      next_[a] = t0 + (float(cell_[a] + 1) - p[a]) / db[a];
      delta_[a] = 1 / db[a];
    } else if (db[a] < 0) {
      step_[a] = -1;
      next_[a] = t0 + (float(cell_[a]) - p[a]) / db[a];
      delta_[a] = -1 / db[a];
    } else {
      step_[a] = 0;
      next_[a] = kInf;
      delta_[a] = kInf;
    }
  }
  t_ = t0;
  t1_ = t1;
  done_ = false;
}

bool MajorantIterator::next_cell(MajorantSegment *out) {
  while (!done_ && t_ < t1_) {
    const int axis = next_[0] < next_[1] ? (next_[0] < next_[2] ? 0 : 2) : (next_[1] < next_[2] ? 1 : 2);
    const float t_exit = std::min(next_[axis], t1_);
    const float sigma = grid_->block_value(cell_[0], cell_[1], cell_[2]) * per_density_;
    const float t_enter = t_;
    t_ = t_exit;
    cell_[axis] += step_[axis];
    if (cell_[axis] < 0 || cell_[axis] >= grid_->block_dims[axis]) done_ = true;
    next_[axis] += delta_[axis];
    if (sigma > 0 && t_exit > t_enter) {
      *out = {t_enter, t_exit, sigma};
      return true;
    }
  }
  done_ = true;
  return false;
}

bool MajorantIterator::next(MajorantSegment *out) {
  if (box_pending_) {
    box_pending_ = false;
    done_ = true;
    *out = box_;
    return true;
  }
  if (!grid_) return false;
  // Merge runs of equal majorants: fewer restarts of the exponential steps.
  MajorantSegment seg;
  if (!have_pending_) {
    if (!next_cell(&pending_)) return false;
    have_pending_ = true;
  }
  while (next_cell(&seg)) {
    if (seg.t0 == pending_.t1 && seg.sigma_bar == pending_.sigma_bar) {
      pending_.t1 = seg.t1;
      continue;
    }
    *out = pending_;
    pending_ = seg;
    return true;
  }
  have_pending_ = false;
  *out = pending_;
  return true;
}

}  // namespace tessera
