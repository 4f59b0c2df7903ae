// Private to implicit/: the OpenVDB grid behind LevelSet. Only OpenVDB-heavy .cpp files include it.
#pragma once
#include <openvdb/openvdb.h>

#include "core/kernel.h"
#include "implicit/level_set.h"

namespace leman::implicit {

/// Every 8^3 block of the level set's index box as a pointer to 512 values: the leaf's own buffer,
/// or a shared block holding the constant value of a tile or of the background. A voxel is then
/// one array read and one buffer read, with no tree walk and no accessor cache to keep per
/// thread; the tree stays the one owner of the data (the grid is immutable once wrapped).
class LeafTable {
 public:
  static constexpr int kLog = 3, kDim = 1 << kLog;  // LeafNode<float, 3>
  LeafTable() = default;
  LeafTable(const LeafTable&) = delete;  // the blocks point into this table's constants
  LeafTable& operator=(const LeafTable&) = delete;
  explicit LeafTable(const openvdb::FloatGrid& grid);

  /// The block holding voxel c (values at offset (x & 7) << 6 | (y & 7) << 3 | (z & 7)), or
  /// nullptr outside the table, where every value is the background.
  LEMAN_INLINE const float* block(const openvdb::Coord& c) const {
    const unsigned bx = unsigned((c.x() >> kLog) - origin_.x());
    const unsigned by = unsigned((c.y() >> kLog) - origin_.y());
    const unsigned bz = unsigned((c.z() >> kLog) - origin_.z());
    if (bx >= nx_ || by >= ny_ || bz >= nz_) return nullptr;
    return blocks_[(size_t(bx) * ny_ + by) * nz_ + bz];
  }
  static int offset(const openvdb::Coord& c) {
    return ((c.x() & 7) << 6) | ((c.y() & 7) << 3) | (c.z() & 7);
  }
  LEMAN_INLINE float value(const openvdb::Coord& c) const {
    const float* b = block(c);
    return b ? b[offset(c)] : outside_;
  }
  float outside() const { return outside_; }

 private:
  openvdb::Coord origin_;  // block coordinates (voxel >> 3) of entry (0, 0, 0)
  unsigned nx_ = 0, ny_ = 0, nz_ = 0;
  std::vector<const float*> blocks_;
  std::vector<std::vector<float>> constants_;  // one 512-value block per distinct tile value
  float outside_ = 0;
};

/// A coarse lower bound of a level set's trilinear value: for each cell of kCell^3 stencil bases,
/// the least voxel value any 2x2x2 stencil based in the cell reads (the interpolant is a convex
/// combination of its corners, so it is never below that). One array read tells a union query
/// that a muscle cannot be the nearest, before its tree is touched.
struct LowerBounds {
  static constexpr int kCell = 4;
  openvdb::Coord origin;  // first stencil base of cell (0, 0, 0)
  int nx = 0, ny = 0, nz = 0;
  std::vector<float> min;
  float outside = 0;  // beyond the array every corner is background

  static int floor_div(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }
  /// Lower bound at index-space point (x, y, z).
  LEMAN_INLINE float at(double x, double y, double z) const {
    static_assert(kCell == 4, "the cell index below divides by shifting");
    const unsigned cx = unsigned((int(std::floor(x)) - origin.x()) >> 2);
    const unsigned cy = unsigned((int(std::floor(y)) - origin.y()) >> 2);
    const unsigned cz = unsigned((int(std::floor(z)) - origin.z()) >> 2);
    if (cx >= unsigned(nx) || cy >= unsigned(ny) || cz >= unsigned(nz)) return outside;
    return min[(size_t(cx) * size_t(ny) + size_t(cy)) * size_t(nz) + size_t(cz)];
  }
};

/// The bounds of `grid` (every value below its background counts, tiles included).
LowerBounds lower_bounds(const openvdb::FloatGrid& grid);

struct LevelSet::Impl {
  openvdb::FloatGrid::Ptr grid;  // never modified once wrapped: the table points into it
  double dx = 0;
  double band = 0;  // exterior band, world units (background value)
  Box3 bounds;
  Box3 surface;
  LowerBounds lower;
  LeafTable table;
  explicit Impl(openvdb::FloatGrid::Ptr g) : grid(std::move(g)), table(*grid) {}
};

/// Calls openvdb::initialize() once.
void ensure_openvdb();

/// A LevelSet around a built signed-distance grid: voxel size, band and bounds read from it.
/// Throws Error when the grid holds no surface.
LevelSet wrap_grid(openvdb::FloatGrid::Ptr grid);

/// Trilinear value and index-space gradient from the 8 corners around index point (x, y, z).
LEMAN_INLINE float trilinear(const LeafTable& table, double x, double y, double z, float* grad) {
  const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const openvdb::Coord c{int(fx), int(fy), int(fz)};
  const float u = float(x - fx), v = float(y - fy), w = float(z - fz);
  float s[8];
  // The 2x2x2 stencil inside one block (7 times in 8 per axis) is read from that block alone.
  const int lx = c.x() & 7, ly = c.y() & 7, lz = c.z() & 7;
  if (lx < 7 && ly < 7 && lz < 7) {
    const float* d = table.block(c);
    if (d) {
      const int o = (lx << 6) | (ly << 3) | lz;  // x major, z minor
      s[0] = d[o];
      s[1] = d[o + 64];
      s[2] = d[o + 8];
      s[3] = d[o + 72];
      s[4] = d[o + 1];
      s[5] = d[o + 65];
      s[6] = d[o + 9];
      s[7] = d[o + 73];
    } else {
      for (float& q : s) q = table.outside();
    }
  } else {
    s[0] = table.value(c);
    s[1] = table.value(c.offsetBy(1, 0, 0));
    s[2] = table.value(c.offsetBy(0, 1, 0));
    s[3] = table.value(c.offsetBy(1, 1, 0));
    s[4] = table.value(c.offsetBy(0, 0, 1));
    s[5] = table.value(c.offsetBy(1, 0, 1));
    s[6] = table.value(c.offsetBy(0, 1, 1));
    s[7] = table.value(c.offsetBy(1, 1, 1));
  }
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

}  // namespace leman::implicit
