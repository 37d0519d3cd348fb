// The NanoVDB half of VolumeGrid, shared by grid.cpp (lookups) and vdb_io.cpp (loading).
#pragma once

#include <nanovdb/NanoVDB.h>
#include <nanovdb/util/GridHandle.h>
#include <nanovdb/util/HostBuffer.h>

#include "volumes/grid.h"

namespace tessera {

struct VolumeGrid::Nano {
  explicit Nano(nanovdb::GridHandle<nanovdb::HostBuffer> &&h) : handle(std::move(h)) {
    float_grid = handle.grid<float>();
    vec3_grid = handle.grid<nanovdb::Vec3f>();
  }
  nanovdb::GridHandle<nanovdb::HostBuffer> handle;
  const nanovdb::FloatGrid *float_grid = nullptr;
  const nanovdb::Vec3fGrid *vec3_grid = nullptr;
};

}  // namespace tessera
