// A VDB grid held for rendering: NanoVDB's compact, read-only tree for trilinear lookups,
// plus a majorant grid (the maximum value over blocks of 8^3 voxels) for delta tracking.
// Grids are loaded once per (file, grid name) and shared by every volume and frame.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "math/vec.h"

namespace tessera {

class VolumeGrid {
 public:
  enum class ValueType : uint8_t { float_scalar, vec3 };

  VolumeGrid();
  ~VolumeGrid();
  VolumeGrid(const VolumeGrid &) = delete;
  VolumeGrid &operator=(const VolumeGrid &) = delete;

  ValueType value_type() const { return type_; }
  const std::string &name() const { return name_; }
  const std::string &file() const { return file_; }
  uint64_t active_voxels() const { return active_voxels_; }
  uint64_t nan_voxels() const { return nan_voxels_; }
  size_t memory_bytes() const;
  // Index space to the grid's own world (the Volume prim's local space), USD row layout.
  const double *index_to_local() const { return index_to_local_; }
  // Active index-space box (inclusive voxel centres) and its local-space box.
  void index_bounds(int lo[3], int hi[3]) const;
  void local_bounds(Vec3 *lo, Vec3 *hi) const;

  // Trilinear lookups at an index-space position (voxel centres at integers).
  float sample_float(Vec3 index_pos) const;
  Vec3 sample_vec3(Vec3 index_pos) const;

  // The majorant grid, in blocks of kBlock voxels: the maximum |value| that trilinear
  // interpolation can return anywhere inside the block.
  static constexpr int kBlock = 8;
  int block_origin[3] = {0, 0, 0};  // index of the first voxel of block (0,0,0)
  int block_dims[3] = {0, 0, 0};
  std::vector<float> block_max;
  float block_value(int bx, int by, int bz) const {
    return block_max[(size_t(bz) * block_dims[1] + by) * block_dims[0] + bx];
  }
  float max_value() const { return max_value_; }

 private:
  friend std::shared_ptr<VolumeGrid> load_vdb_grid(const std::string &, const std::string &, int);
  template <class GridT, class Magnitude>
  friend void hold_grid(GridT &, VolumeGrid &, const std::string &, ValueType, Magnitude);
  struct Nano;
  std::unique_ptr<Nano> nano_;
  ValueType type_ = ValueType::float_scalar;
  std::string name_, file_;
  uint64_t active_voxels_ = 0, nan_voxels_ = 0;
  double index_to_local_[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  int index_lo_[3] = {0, 0, 0}, index_hi_[3] = {0, 0, 0};
  float max_value_ = 0;
};

// Loads grid `name` (the `index`-th of that name when >= 0) from an OpenVDB file, or
// returns the cached copy. Throws FileNotFound/KeyError/ValueError-mapped exceptions.
std::shared_ptr<VolumeGrid> load_vdb_grid(const std::string &path, const std::string &name, int index = -1);

struct DenseGrid {
  std::string name;
  int dims[3];
  int channels;                // 1 or 3
  std::vector<float> values;   // [i][j][k][c], C order
  float voxel_size;
  Vec3 origin;
};
// Writes dense arrays as a VDB file (zeros left inactive): how the tests make their VDBs.
void write_vdb(const std::string &path, const std::vector<DenseGrid> &grids);

struct GridNotFound : std::runtime_error {
  using std::runtime_error::runtime_error;
};
struct VdbFileNotFound : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace tessera
