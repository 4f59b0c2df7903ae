// Private to implicit/: the OpenVDB grid behind LevelSet. Only OpenVDB-heavy .cpp files include it.
#pragma once
#include <openvdb/openvdb.h>

#include "implicit/level_set.h"

namespace leman::implicit {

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
  float at(double x, double y, double z) const {
    const int cx = floor_div(int(std::floor(x)) - origin.x(), kCell);
    const int cy = floor_div(int(std::floor(y)) - origin.y(), kCell);
    const int cz = floor_div(int(std::floor(z)) - origin.z(), kCell);
    if (cx < 0 || cy < 0 || cz < 0 || cx >= nx || cy >= ny || cz >= nz) return outside;
    return min[(size_t(cx) * size_t(ny) + size_t(cy)) * size_t(nz) + size_t(cz)];
  }
};

/// The bounds of `grid` (every value below its background counts, tiles included).
LowerBounds lower_bounds(const openvdb::FloatGrid& grid);

struct LevelSet::Impl {
  openvdb::FloatGrid::Ptr grid;
  double dx = 0;
  double band = 0;  // exterior band, world units (background value)
  Box3 bounds;
  Box3 surface;
  LowerBounds lower;
};

/// Calls openvdb::initialize() once.
void ensure_openvdb();

/// A LevelSet around a built signed-distance grid: voxel size, band and bounds read from it.
/// Throws Error when the grid holds no surface.
LevelSet wrap_grid(openvdb::FloatGrid::Ptr grid);

/// Trilinear value and index-space gradient from the 8 corners around index point (x, y, z).
template <typename Accessor>
inline float trilinear(Accessor& acc, double x, double y, double z, float* grad) {
  const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const openvdb::Coord c{int(fx), int(fy), int(fz)};
  const float u = float(x - fx), v = float(y - fy), w = float(z - fz);
  float s[8];
  // Fast path: the 2x2x2 stencil inside one leaf (7 times in 8 per axis) is read straight from the
  // leaf's buffer, one tree lookup instead of eight.
  using Leaf = openvdb::FloatTree::LeafNodeType;
  const int lx = c.x() & 7, ly = c.y() & 7, lz = c.z() & 7;
  const Leaf* leaf = (lx < 7 && ly < 7 && lz < 7) ? acc.probeConstLeaf(c) : nullptr;
  if (leaf) {
    const float* d = leaf->buffer().data();
    const int o = (lx << 6) | (ly << 3) | lz;  // LeafNode<float, 3> offset: x major, z minor
    s[0] = d[o];
    s[1] = d[o + 64];
    s[2] = d[o + 8];
    s[3] = d[o + 72];
    s[4] = d[o + 1];
    s[5] = d[o + 65];
    s[6] = d[o + 9];
    s[7] = d[o + 73];
  } else {
    s[0] = acc.getValue(c);
    s[1] = acc.getValue(c.offsetBy(1, 0, 0));
    s[2] = acc.getValue(c.offsetBy(0, 1, 0));
    s[3] = acc.getValue(c.offsetBy(1, 1, 0));
    s[4] = acc.getValue(c.offsetBy(0, 0, 1));
    s[5] = acc.getValue(c.offsetBy(1, 0, 1));
    s[6] = acc.getValue(c.offsetBy(0, 1, 1));
    s[7] = acc.getValue(c.offsetBy(1, 1, 1));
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
