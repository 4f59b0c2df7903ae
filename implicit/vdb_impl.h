// Private to implicit/: the OpenVDB grid behind LevelSet. Only OpenVDB-heavy .cpp files include it.
#pragma once
#include <openvdb/openvdb.h>

#include "core/kernel.h"
#include "implicit/level_set.h"

namespace leman::implicit {

/// The level set cut into 8^3 blocks of stencil bases. Each block keeps its own values plus one
/// layer of its +x, +y and +z neighbours' (9^3 values), so the 2x2x2 stencil of any point is read
/// from one block with no edge case; and the least value the stencils of each of its eight 4^3
/// sub-cells of bases read (the interpolant is a convex combination of its corners, so it is never
/// below that). One table read gives a union query both a lower bound, which may rule the muscle
/// out before any value is read, and the values to sample if not. The table owns copies of the
/// values: the grid behind it is immutable once wrapped.
class BlockTable {
 public:
  static constexpr int kLog = 3, kDim = 1 << kLog, kPad = kDim + 1;
  /// Floats from one block to the next: 9^3 values rounded up to whole 64-byte lines.
  static constexpr int kStride = (kPad * kPad * kPad + 15) / 16 * 16;
  struct Entry {
    const float* values;  ///< the block's 9^3 values, x major, z minor
    float lower[8];       ///< least value read by the stencils of each sub-cell (see sub_cell)
  };

  BlockTable() = default;
  BlockTable(const BlockTable&) = delete;  // the entries point into this table's values
  BlockTable& operator=(const BlockTable&) = delete;
  explicit BlockTable(const openvdb::FloatGrid& grid);

  /// The entry of the block holding stencil base (x, y, z), or nullptr outside the table, where
  /// every value a stencil reads is the background.
  LEMAN_INLINE const Entry* entry(int x, int y, int z) const {
    const unsigned bx = unsigned((x >> kLog) - ox_);
    const unsigned by = unsigned((y >> kLog) - oy_);
    const unsigned bz = unsigned((z >> kLog) - oz_);
    if (bx >= nx_ || by >= ny_ || bz >= nz_) return nullptr;
    return &entries_[(size_t(bx) * ny_ + by) * nz_ + bz];
  }
  /// Offset of stencil base (x, y, z) in its block's values.
  static LEMAN_INLINE int offset(int x, int y, int z) {
    return ((x & 7) * kPad + (y & 7)) * kPad + (z & 7);
  }
  /// Which 4^3 sub-cell of its block base (x, y, z) lies in.
  static LEMAN_INLINE int sub_cell(int x, int y, int z) {
    return ((x & 4) >> 0) | ((y & 4) >> 1) | ((z & 4) >> 2);
  }
  float outside() const { return outside_; }
  /// Blocks stored with their own values (the rest share one constant block per value).
  size_t stored_blocks() const { return stored_; }

 private:
  int ox_ = 0, oy_ = 0, oz_ = 0;  // block coordinates (voxel >> 3) of entry (0, 0, 0)
  unsigned nx_ = 0, ny_ = 0, nz_ = 0;
  std::vector<Entry> entries_;
  std::vector<float> values_;  // kStride floats per stored block, then per constant value
  size_t stored_ = 0;
  float outside_ = 0;
};

struct LevelSet::Impl {
  openvdb::FloatGrid::Ptr grid;  // never modified once wrapped: the table points into it
  double dx = 0;
  double band = 0;  // exterior band, world units (background value)
  Box3 bounds;
  Box3 surface;
  BlockTable table;
  explicit Impl(openvdb::FloatGrid::Ptr g) : grid(std::move(g)), table(*grid) {}
};

/// Calls openvdb::initialize() once.
void ensure_openvdb();

/// A LevelSet around a built signed-distance grid: voxel size, band and bounds read from it.
/// Throws Error when the grid holds no surface.
LevelSet wrap_grid(openvdb::FloatGrid::Ptr grid);

/// Trilinear value and index-space gradient at fractions (u, v, w) of the stencil whose first
/// corner is `d` in a block of a BlockTable.
LEMAN_INLINE float trilinear_at(const float* d, float u, float v, float w, float* grad) {
  constexpr int X = BlockTable::kPad * BlockTable::kPad, Y = BlockTable::kPad;
  const float s[8] = {d[0], d[X], d[Y], d[X + Y], d[1], d[X + 1], d[Y + 1], d[X + Y + 1]};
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
  const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const int cx = int(fx), cy = int(fy), cz = int(fz);
  const BlockTable::Entry* e = table.entry(cx, cy, cz);
  if (!e) {
    if (grad) grad[0] = grad[1] = grad[2] = 0;
    return table.outside();
  }
  return trilinear_at(e->values + BlockTable::offset(cx, cy, cz), float(x - fx), float(y - fy),
                      float(z - fz), grad);
}

}  // namespace leman::implicit
