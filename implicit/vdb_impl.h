// Private to implicit/: the OpenVDB grid behind LevelSet. Only OpenVDB-heavy .cpp files include it.
#pragma once
#include <openvdb/openvdb.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "core/kernel.h"
#include "implicit/level_set.h"

namespace leman::implicit {

/// The level set cut into 8^3 blocks of stencil bases. Each block keeps its own values plus one
/// layer of its +x, +y and +z neighbours', laid out so that the 2x2x2 stencil of any base is
/// eight consecutive floats: for each (x, y) column of bases, for z = 0 .. 8, the four values
/// (x, y, z), (x+1, y, z), (x, y+1, z), (x+1, y+1, z). A stencil is then one 32-byte read that
/// lies in one cache line three times in four, with no edge case at the block's faces. Each block
/// also keeps a lower bound on what the stencils of each of its eight 4^3 sub-cells of bases
/// interpolate: the least value they read (the interpolant is a convex combination of its
/// corners), less 2^-16 of the largest magnitude they read, which covers the rounding of the
/// interpolation in single precision. One table read gives a union query both a bound, which may
/// rule the muscle out before any value is read, and the values to sample if not. The table owns
/// copies of the values: the grid behind it is immutable once wrapped.
class BlockTable {
 public:
  static constexpr int kLog = 3, kDim = 1 << kLog, kPad = kDim + 1;
  /// Floats from one (x, y) column of stencils to the next: nine z layers of four values.
  static constexpr int kColumn = 4 * kPad;
  /// Floats from one block to the next: 8 x 8 columns, a whole number of 64-byte lines.
  static constexpr int kStride = kDim * kDim * kColumn;
  struct Entry {
    uint32_t first;  ///< index in values() of the block's first stencil
    float lower[8];  ///< lower bound over the stencils of each sub-cell (see sub_cell)
  };

  BlockTable() = default;
  BlockTable(const BlockTable&) = delete;  // the entries point into this table's values
  BlockTable& operator=(const BlockTable&) = delete;
  explicit BlockTable(const openvdb::FloatGrid& grid);

  /// Index in entries() of the block holding stencil base (x, y, z), or -1 outside the table,
  /// where every value a stencil reads is the background.
  LEMAN_INLINE long index(int x, int y, int z) const {
    const unsigned bx = unsigned((x >> kLog) - origin_[0]);
    const unsigned by = unsigned((y >> kLog) - origin_[1]);
    const unsigned bz = unsigned((z >> kLog) - origin_[2]);
    if (bx >= blocks_[0] || by >= blocks_[1] || bz >= blocks_[2]) return -1;
    return long((size_t(bx) * blocks_[1] + by) * blocks_[2] + bz);
  }
  /// Offset of stencil base (x, y, z) in its block's values.
  static LEMAN_INLINE int offset(int x, int y, int z) {
    return ((x & 7) * kDim + (y & 7)) * kColumn + 4 * (z & 7);
  }
  /// Which 4^3 sub-cell of its block base (x, y, z) lies in.
  static LEMAN_INLINE int sub_cell(int x, int y, int z) {
    return ((x & 4) >> 0) | ((y & 4) >> 1) | ((z & 4) >> 2);
  }

  /// The stencil around index point (x, y, z): its block's entry, its first corner and the
  /// point's fractions in it. False outside the table.
  struct Stencil {
    const Entry* entry;
    const float* corner;
    int sub;
    float u, v, w;
  };
  LEMAN_INLINE bool find(double x, double y, double z, Stencil& s) const {
    const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
    const int cx = int(fx), cy = int(fy), cz = int(fz);
    const long e = index(cx, cy, cz);
    if (e < 0) return false;
    s.entry = &entries_[size_t(e)];
    s.corner = values_.data() + s.entry->first + offset(cx, cy, cz);
    s.sub = sub_cell(cx, cy, cz);
    s.u = float(x - fx);
    s.v = float(y - fy);
    s.w = float(z - fz);
    return true;
  }

  float outside() const { return outside_; }
  /// Bytes the table holds.
  size_t memory_bytes() const { return entries_.size() * sizeof(Entry) + values_.size() * sizeof(float); }
  /// Blocks stored with their own values (the rest share one constant block per value).
  size_t stored_blocks() const { return stored_; }
  /// The layout, for kernels that compute indices themselves: block coordinates (voxel >> 3) of
  /// entry 0 and the table's extent in blocks along each axis, x major.
  int origin(int axis) const { return origin_[axis]; }
  unsigned blocks(int axis) const { return blocks_[axis]; }
  const Entry* entries() const { return entries_.data(); }
  const float* values() const { return values_.data(); }

 private:
  int origin_[3] = {0, 0, 0};
  unsigned blocks_[3] = {0, 0, 0};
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
