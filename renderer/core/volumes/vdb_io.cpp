// OpenVDB's side: reading .vdb files into NanoVDB (with a majorant grid) and writing
// test files. The only translation unit that includes OpenVDB's heavy headers.
#include <openvdb/openvdb.h>
#include <openvdb/tools/ValueTransformer.h>

#include <nanovdb/util/OpenToNanoVDB.h>

#include <filesystem>
#include <ios>
#include <new>
#include <map>
#include <mutex>
#include <stdexcept>

#include "volumes/grid.h"
#include "volumes/grid_nano.h"

namespace tessera {

namespace {

std::once_flag vdb_init;
std::mutex cache_mutex;
std::map<std::tuple<std::string, std::string, int>, std::weak_ptr<VolumeGrid>> cache;

// Highest |value| a trilinear lookup can reach in each block: a voxel touches every
// point within one voxel of its centre, so it counts for blocks within that reach.
template <class GridT, class Magnitude>
void build_majorant(const GridT &grid, VolumeGrid &out, Magnitude magnitude) {
  openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
  const int B = VolumeGrid::kBlock;
  for (int a = 0; a < 3; ++a) {
    out.block_origin[a] = box.min()[a] - 1;
    int extent = box.max()[a] + 1 - out.block_origin[a] + 1;
    out.block_dims[a] = (extent + B - 1) / B;
  }
  out.block_max.assign(size_t(out.block_dims[0]) * out.block_dims[1] * out.block_dims[2], 0.0f);
  auto block_of = [&](int v, int a) {
    return std::clamp((v - out.block_origin[a]) / B, 0, out.block_dims[a] - 1);
  };
  for (auto it = grid.cbeginValueOn(); it; ++it) {
    const float v = magnitude(*it);
    if (!(v > 0)) continue;
    openvdb::CoordBBox vb;
    it.getBoundingBox(vb);  // one voxel, or a whole tile
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      lo[a] = block_of(vb.min()[a] - 1, a);
      hi[a] = block_of(vb.max()[a] + 1, a);
    }
    for (int z = lo[2]; z <= hi[2]; ++z)
      for (int y = lo[1]; y <= hi[1]; ++y)
        for (int x = lo[0]; x <= hi[0]; ++x) {
          float &m = out.block_max[(size_t(z) * out.block_dims[1] + y) * out.block_dims[0] + x];
          m = std::max(m, v);
        }
  }
}

void copy_transform(const openvdb::GridBase &grid, double out[16]) {
  // Index -> grid world, written in USD's row-vector layout.
  const openvdb::math::Transform &xf = grid.transform();
  openvdb::Vec3d o = xf.indexToWorld(openvdb::Vec3d(0, 0, 0));
  for (int r = 0; r < 3; ++r) {
    openvdb::Vec3d e(0, 0, 0);
    e[r] = 1;
    openvdb::Vec3d axis = xf.indexToWorld(e) - o;
    for (int c = 0; c < 3; ++c) out[r * 4 + c] = axis[c];
    out[r * 4 + 3] = 0;
  }
  for (int c = 0; c < 3; ++c) out[12 + c] = o[c];
  out[15] = 1;
}

template <class GridT, class FromDense>
typename GridT::Ptr dense_to_grid(const DenseGrid &d, openvdb::math::Transform::Ptr xf, FromDense value_at) {
  auto g = GridT::create(typename GridT::ValueType(openvdb::zeroVal<typename GridT::ValueType>()));
  g->setName(d.name);
  g->setTransform(xf);
  auto acc = g->getAccessor();
  const size_t ny = d.dims[1], nz = d.dims[2];
  for (size_t i = 0; i < size_t(d.dims[0]); ++i)
    for (size_t j = 0; j < ny; ++j)
      for (size_t k = 0; k < nz; ++k) {
        auto v = value_at(&d.values[((i * ny + j) * nz + k) * size_t(d.channels)]);
        if (v != openvdb::zeroVal<typename GridT::ValueType>()) acc.setValue(openvdb::Coord(int(i), int(j), int(k)), v);
      }
  return g;
}

bool finite_value(float v) { return std::isfinite(v); }
bool finite_value(const openvdb::Vec3s &v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }

}  // namespace

// The grid as the renderer holds it: NaN voxels emptied (they would poison every lookup
// near them; they are counted for the warning), majorants built, NanoVDB made.
template <class GridT, class Magnitude>
void hold_grid(GridT &g, VolumeGrid &out, const std::string &path, VolumeGrid::ValueType type, Magnitude magnitude) {
  uint64_t nans = 0;
  for (auto it = g.beginValueOn(); it; ++it)
    if (!finite_value(*it)) {
      ++nans;
      it.setValue(openvdb::zeroVal<typename GridT::ValueType>());
    }
  out.nan_voxels_ = nans;
  out.active_voxels_ = g.activeVoxelCount();
  if (out.active_voxels_ == 0) throw std::invalid_argument("grid '" + out.name_ + "' in " + path + " is empty");
  build_majorant(g, out, magnitude);
  out.type_ = type;
  out.nano_ = std::make_unique<VolumeGrid::Nano>(nanovdb::openToNanoVDB(g));
}

std::shared_ptr<VolumeGrid> load_vdb_grid(const std::string &path, const std::string &name, int index) {
  std::call_once(vdb_init, [] { openvdb::initialize(); });
  std::error_code ec;
  std::string real = std::filesystem::weakly_canonical(path, ec).string();
  if (ec || !std::filesystem::exists(real)) throw VdbFileNotFound("no such VDB file: " + path);
  const auto key = std::make_tuple(real, name, index);
  {
    std::lock_guard<std::mutex> lock(cache_mutex);
    auto it = cache.find(key);
    if (it != cache.end())
      if (auto alive = it->second.lock()) return alive;
  }

  openvdb::GridBase::Ptr base;
  std::string names;
  try {
    openvdb::io::File file(real);
    file.open(false);
    int seen = 0;
    for (auto n = file.beginName(); n != file.endName(); ++n) names += (names.empty() ? "" : ", ") + n.gridName();
    openvdb::GridPtrVecPtr all = file.getGrids();
    for (auto &g : *all) {
      if (g->getName() != name) continue;
      if (index < 0 || seen == index) {
        base = g;
        break;
      }
      ++seen;
    }
    file.close();
  } catch (const openvdb::Exception &e) {
    throw std::invalid_argument("cannot read VDB file " + path + ": " + e.what());
  } catch (const std::bad_alloc &) {
    // A truncated or corrupt file gives OpenVDB garbage sizes to allocate.
    throw std::invalid_argument("cannot read VDB file " + path + ": it is truncated or corrupt");
  } catch (const std::ios_base::failure &e) {
    throw std::invalid_argument("cannot read VDB file " + path + ": " + e.what());
  }
  // The file lists the grid but its data did not read: a truncated file, not a wrong name.
  if (!base && names.empty())
    throw std::invalid_argument("VDB file " + path + " holds no grids: it is truncated, corrupt or empty");
  if (!base && (", " + names + ", ").find(", " + name + ", ") != std::string::npos)
    throw std::invalid_argument("cannot read grid '" + name + "' of VDB file " + path + ": it is truncated or corrupt");
  if (!base) throw GridNotFound("grid '" + name + "' not in " + path + " (it has: " + names + ")");

  auto grid = std::make_shared<VolumeGrid>();
  grid->name_ = name;
  grid->file_ = path;
  copy_transform(*base, grid->index_to_local_);
  if (auto fg = openvdb::gridPtrCast<openvdb::FloatGrid>(base)) {
    hold_grid(*fg, *grid, path, VolumeGrid::ValueType::float_scalar, [](float v) { return std::fabs(v); });
  } else if (auto vg = openvdb::gridPtrCast<openvdb::Vec3SGrid>(base)) {
    hold_grid(*vg, *grid, path, VolumeGrid::ValueType::vec3, [](const openvdb::Vec3s &v) {
      return std::max({std::fabs(v[0]), std::fabs(v[1]), std::fabs(v[2])});
    });
  } else {
    throw std::invalid_argument("grid '" + name + "' in " + path + " has value type " + base->valueType() +
                                "; Tessera reads float and vec3s grids");
  }
  openvdb::CoordBBox box = base->evalActiveVoxelBoundingBox();
  for (int a = 0; a < 3; ++a) {
    grid->index_lo_[a] = box.min()[a];
    grid->index_hi_[a] = box.max()[a];
  }
  grid->max_value_ = 0;
  for (float m : grid->block_max) grid->max_value_ = std::max(grid->max_value_, m);
  std::lock_guard<std::mutex> lock(cache_mutex);
  cache[key] = grid;
  return grid;
}

void write_vdb(const std::string &path, const std::vector<DenseGrid> &grids) {
  std::call_once(vdb_init, [] { openvdb::initialize(); });
  openvdb::GridPtrVec out;
  for (const DenseGrid &d : grids) {
    auto xf = openvdb::math::Transform::createLinearTransform(d.voxel_size);
    xf->postTranslate(openvdb::Vec3d(d.origin.x, d.origin.y, d.origin.z));
    if (d.channels == 1)
      out.push_back(dense_to_grid<openvdb::FloatGrid>(d, xf, [](const float *v) { return v[0]; }));
    else
      out.push_back(dense_to_grid<openvdb::Vec3SGrid>(d, xf, [](const float *v) { return openvdb::Vec3s(v[0], v[1], v[2]); }));
  }
  openvdb::io::File file(path);
  file.write(out);
  file.close();
}

}  // namespace tessera
