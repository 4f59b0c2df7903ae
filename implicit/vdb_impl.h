// Private to implicit/: the OpenVDB grid behind LevelSet. Only OpenVDB-heavy .cpp files include it.
#pragma once
#include <openvdb/openvdb.h>

#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include "core/kernel.h"
#include "implicit/block_table.h"
#include "implicit/level_set.h"

namespace leman::implicit {

using FloatLeaf = openvdb::FloatTree::LeafNodeType;

/// Blocks of an OpenVDB grid for a BlockTable (one thread at a time: it caches an accessor).
class GridBlocks final : public BlockSource {
 public:
  explicit GridBlocks(const openvdb::FloatGrid& grid)
      : grid_(grid), acc_(grid.getConstAccessor()) {}
  const float* leaf(int bx, int by, int bz, float& value) const override;
  bool extent(BlockCoord& lo, BlockCoord& hi) const override;
  float background() const override { return grid_.background(); }

 private:
  const openvdb::FloatGrid& grid_;
  mutable openvdb::FloatGrid::ConstAccessor acc_;
};

/// What a sculpt session's snapshot needs to make its grid when asked: the session's starting
/// grid and copies of the leaves the session had changed when the snapshot was taken.
struct GridDelta {
  openvdb::FloatGrid::ConstPtr base;
  std::vector<std::shared_ptr<const FloatLeaf>> leaves;
};

struct LevelSet::Impl {
  double dx = 0;
  double band = 0;  // exterior band, world units (background value)
  Box3 bounds;
  Box3 surface;
  BlockTable table;  // owns its values: the union query reads only this
  /// Wraps a built grid, which is never modified after.
  explicit Impl(openvdb::FloatGrid::Ptr g);
  /// A sculpt snapshot: `previous`'s table with the blocks `dirty` read anew from `current`, the
  /// rest shared; its grid is made from `delta` on first use. Bounds are the caller's to set.
  Impl(const Impl& previous, const openvdb::FloatGrid& current,
       const std::vector<BlockCoord>& dirty, std::shared_ptr<const GridDelta> delta);
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;
  /// The grid (a snapshot makes it once, on first use; safe from any thread).
  const openvdb::FloatGrid& grid() const;
  /// The same, shared.
  openvdb::FloatGrid::ConstPtr grid_ptr() const {
    grid();
    return grid_;
  }

 private:
  mutable std::once_flag made_;
  mutable openvdb::FloatGrid::ConstPtr grid_;
  std::shared_ptr<const GridDelta> delta_;
};

/// Calls openvdb::initialize() once.
void ensure_openvdb();

/// A LevelSet around a built signed-distance grid: voxel size, band and bounds read from it.
/// Throws Error when the grid holds no surface.
LevelSet wrap_grid(openvdb::FloatGrid::Ptr grid);

/// Trilinear value and index-space gradient at fractions (u, v, w) of the stencil `s` of a
/// BlockTable: its eight corners (x, y, z), (x+1, y, z), (x, y+1, z), (x+1, y+1, z), then the
/// same at z+1.
LEMAN_INLINE float trilinear_at(const float* s, float u, float v, float w, float* grad) {
  // Bilinear in (v, w) of the x-edges, then linear in u; derivatives of the same interpolant.
  const float a00 = s[0] + u * (s[1] - s[0]), a10 = s[2] + u * (s[3] - s[2]);
  const float a01 = s[4] + u * (s[5] - s[4]), a11 = s[6] + u * (s[7] - s[6]);
  const float b0 = a00 + v * (a10 - a00), b1 = a01 + v * (a11 - a01);
  if (grad) {
    const float d00 = s[1] - s[0], d10 = s[3] - s[2], d01 = s[5] - s[4], d11 = s[7] - s[6];
    const float e0 = d00 + v * (d10 - d00), e1 = d01 + v * (d11 - d01);
    grad[0] = e0 + w * (e1 - e0);
    grad[1] = (a10 - a00) + w * ((a11 - a01) - (a10 - a00));
    grad[2] = b1 - b0;
  }
  return b0 + w * (b1 - b0);
}

/// Trilinear value and index-space gradient from the 8 corners around index point (x, y, z).
LEMAN_INLINE float trilinear(const BlockTable& table, double x, double y, double z, float* grad) {
  BlockTable::Stencil s;
  if (!table.find(x, y, z, s)) {
    if (grad) grad[0] = grad[1] = grad[2] = 0;
    return table.outside();
  }
  return trilinear_at(s.corner, s.u, s.v, s.w, grad);
}

}  // namespace leman::implicit
