// Building, measuring and polygonising level sets (OpenVDB).
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>
#include <map>
#include <mutex>

#include "core/error.h"
#include "core/memory.h"
#include "implicit/vdb_impl.h"

namespace leman::implicit {

void ensure_openvdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

namespace {

struct IndexBox {
  openvdb::Coord lo, hi;
  double count() const {  // in double: the product of three spans can pass any integer type
    return (double(hi.x()) - lo.x() + 1) * (double(hi.y()) - lo.y() + 1) * (double(hi.z()) - lo.z() + 1);
  }
};

// The voxels covering `b`. Index coordinates are 32-bit: bounds (or a voxel size) that would put
// them past 2^30 are refused before converting, where the conversion would be undefined.
IndexBox index_box(const Box3& b, double dx) {
  IndexBox ib;
  for (int a = 0; a < 3; ++a) {
    const double lo = std::floor(b.min[a] / dx), hi = std::ceil(b.max[a] / dx);
    if (!(lo >= -1073741824.0 && hi <= 1073741824.0 && lo <= hi))
      throw Error("level set: bounds [" + std::to_string(b.min[a]) + ", " + std::to_string(b.max[a]) +
                  "] m are too far from the origin for voxels of " + std::to_string(dx) +
                  " m; move the muscle closer or increase the voxel size");
    ib.lo[a] = int(lo);
    ib.hi[a] = int(hi);
  }
  return ib;
}

// Samples `field` at every voxel centre of `ib` (parallel, into a dense array) and writes the
// values into a new grid; values are clamped to +-clamp to keep the tree small.
openvdb::FloatGrid::Ptr sample_grid(const std::function<void(const Positions&, VecX&)>& field,
                                    const IndexBox& ib, double dx, float clamp) {
  const double count = ib.count();
  const std::string size = std::to_string(long(ib.hi.x()) - ib.lo.x() + 1) + " x " +
                           std::to_string(long(ib.hi.y()) - ib.lo.y() + 1) + " x " +
                           std::to_string(long(ib.hi.z()) - ib.lo.z() + 1) + " voxels";
  check(count > 0 && count <= 50'000'000.0,
        "level set: a grid of " + size + " (" + std::to_string(long(std::min(count, 1e18))) +
            ") is too large (limit 50 million); increase the voxel size");
  // Sampling holds each voxel's position and value (32 bytes), the grid about as much again.
  check_memory(count * 64, "level set: sampling a grid of " + size, "increase the voxel size");
  const long n = long(count);
  const auto dim = ib.hi - ib.lo + openvdb::Coord(1);
  Positions pts(n, 3);
  for (long idx = 0; idx < n; ++idx) {
    const long i = idx / (long(dim.y()) * dim.z()), rem = idx % (long(dim.y()) * dim.z());
    const long j = rem / dim.z(), k = rem % dim.z();
    pts.row(idx) = Vec3(ib.lo.x() + i, ib.lo.y() + j, ib.lo.z() + k) * dx;
  }
  VecX values(n);
  field(pts, values);
  auto grid = openvdb::FloatGrid::create(clamp);
  grid->setTransform(openvdb::math::Transform::createLinearTransform(dx));
  auto acc = grid->getAccessor();
  for (long idx = 0; idx < n; ++idx) {
    const long i = idx / (long(dim.y()) * dim.z()), rem = idx % (long(dim.y()) * dim.z());
    const long j = rem / dim.z(), k = rem % dim.z();
    const float v = float(std::clamp(values[idx], -double(clamp), double(clamp)));
    acc.setValue(openvdb::Coord(ib.lo.x() + int(i), ib.lo.y() + int(j), ib.lo.z() + int(k)), v);
  }
  return grid;
}

void to_triangles(const std::vector<openvdb::Vec3s>& points,
                  const std::vector<openvdb::Vec3I>& tris, const std::vector<openvdb::Vec4I>& quads,
                  Positions& vertices, Triangles& triangles) {
  vertices.resize(long(points.size()), 3);
  for (size_t i = 0; i < points.size(); ++i)
    vertices.row(long(i)) = Vec3(points[i].x(), points[i].y(), points[i].z());
  triangles.resize(long(tris.size() + 2 * quads.size()), 3);
  long t = 0;
  for (const auto& tri : tris) triangles.row(t++) = Eigen::RowVector3i(tri[0], tri[1], tri[2]);
  for (const auto& q : quads) {
    // Split along the shorter diagonal for better-shaped triangles.
    const double d02 = (vertices.row(q[0]) - vertices.row(q[2])).squaredNorm();
    const double d13 = (vertices.row(q[1]) - vertices.row(q[3])).squaredNorm();
    if (d02 <= d13) {
      triangles.row(t++) = Eigen::RowVector3i(q[0], q[1], q[2]);
      triangles.row(t++) = Eigen::RowVector3i(q[0], q[2], q[3]);
    } else {
      triangles.row(t++) = Eigen::RowVector3i(q[0], q[1], q[3]);
      triangles.row(t++) = Eigen::RowVector3i(q[1], q[2], q[3]);
    }
  }
  // OpenVDB's winding is inward for negative-inside fields; make normals point outward.
  double signed_volume = 0;
  for (long f = 0; f < triangles.rows(); ++f) {
    const Vec3 a = vertices.row(triangles(f, 0)), b = vertices.row(triangles(f, 1)),
               c = vertices.row(triangles(f, 2));
    signed_volume += a.dot(b.cross(c));
  }
  if (signed_volume < 0) triangles.col(1).swap(triangles.col(2));
}

}  // namespace

LevelSet LevelSet::from_field(const FieldFn& field, const Box3& local_bounds,
                              const LevelSetOptions& options) {
  check(options.voxel_size > 0 && std::isfinite(options.voxel_size),
        "level set: voxel size must be positive, got " + std::to_string(options.voxel_size));
  check(options.exterior_width > 0, "level set: exterior band width must be positive");
  check(!local_bounds.empty(), "level set: empty bounds");
  ensure_openvdb();
  const double dx = options.voxel_size;
  const double band = std::max(options.exterior_width, 3 * dx);
  const IndexBox ib = index_box(local_bounds.padded(band + 2 * dx), dx);
  auto batch = [&](const Positions& p, VecX& out) {
    tbb::parallel_for(tbb::blocked_range<long>(0, p.rows(), 4096),
                      [&](const tbb::blocked_range<long>& r) {
                        for (long i = r.begin(); i < r.end(); ++i) out[i] = field(p.row(i));
                      });
  };
  auto seed = sample_grid(batch, ib, dx, float(band + 4 * dx));
  seed->setGridClass(openvdb::GRID_LEVEL_SET);
  // Rebuild a true signed distance to the zero level; fill the interior so the sign and the
  // gradient are defined at any depth (a fast-moving muscle can swallow skin vertices).
  auto grid = openvdb::tools::levelSetRebuild(*seed, 0.0f, float(band / dx),
                                              std::numeric_limits<float>::max());
  check(grid && grid->activeVoxelCount() > 0, "level set: the field has no surface in its bounds");
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  return wrap_grid(grid);
}

LevelSet wrap_grid(openvdb::FloatGrid::Ptr grid) {
  check(grid && grid->activeVoxelCount() > 0, "level set: empty grid");
  auto impl = std::make_shared<LevelSet::Impl>(grid);
  impl->dx = grid->voxelSize()[0];
  impl->band = grid->background();
  const auto bb = grid->evalActiveVoxelBoundingBox();
  impl->bounds.extend(Vec3(bb.min().x(), bb.min().y(), bb.min().z()) * impl->dx);
  impl->bounds.extend(Vec3(bb.max().x(), bb.max().y(), bb.max().z()) * impl->dx);
  // The zero level lies among the voxels whose value is at most one voxel.
  for (auto it = grid->cbeginValueOn(); it; ++it) {
    if (*it > impl->dx) continue;
    const auto c = it.getCoord();
    impl->surface.extend(Vec3(c.x(), c.y(), c.z()) * impl->dx);
  }
  check(!impl->surface.empty(), "level set: the grid holds no surface");
  impl->surface = impl->surface.padded(impl->dx);
  return LevelSet::from_impl(impl);
}

BlockTable::BlockTable(const openvdb::FloatGrid& grid) : outside_(grid.background()) {
  const auto& tree = grid.constTree();
  // Blocks holding every leaf and every tile that is not the background; outside them every
  // value is the background.
  openvdb::CoordBBox box;
  for (auto it = tree.cbeginValueAll(); it; ++it)
    if (*it != outside_) box.expand(it.getBoundingBox());
  for (auto it = tree.cbeginLeaf(); it; ++it) box.expand(it->getNodeBoundingBox());
  if (box.empty()) return;
  // The table starts one block lower: its bases at the top of a block read the next one.
  for (int a = 0; a < 3; ++a) {
    origin_[a] = (box.min()[a] >> kLog) - 1;
    blocks_[a] = unsigned((box.max()[a] >> kLog) - origin_[a] + 1);
  }
  const unsigned nx = blocks_[0], ny = blocks_[1], nz = blocks_[2];
  // The table is dense over the blocks spanning every stored value: a grid whose few voxels lie
  // far apart asks for a huge one. Its entries, their sources and slots, and the stored blocks'
  // values (at most one per leaf) are sized before any is made.
  const double blocks = double(nx) * ny * nz;
  const std::string span = std::to_string(nx) + " x " + std::to_string(ny) + " x " + std::to_string(nz) +
                           " blocks of 8^3 voxels";
  // The eight-wide kernel indexes entries and values with 32-bit lanes.
  check(blocks < 2147483647.0, "level set: its values spread over " + span +
                                   ", too many for the block table; the grid's voxels lie too far apart");
  check_memory(blocks * (sizeof(Entry) + sizeof(long)) + (double(nx) + 1) * (ny + 1) * (nz + 1) * 16 +
                   double(tree.leafCount() + 2) * kStride * sizeof(float),
               "level set: a block table over " + span, "its voxels lie too far apart; keep the level set compact");

  // The source of each block, one more along each axis for the padding layers: a leaf's buffer,
  // or the constant value of a tile or of the background.
  struct Source {
    const float* leaf;
    float value;
  };
  const unsigned sx = nx + 1, sy = ny + 1, sz = nz + 1;
  std::vector<Source> src(size_t(sx) * sy * sz);
  auto source = [&](unsigned bx, unsigned by, unsigned bz) -> Source& {
    return src[(size_t(bx) * sy + by) * sz + bz];
  };
  for (unsigned bx = 0; bx < sx; ++bx)
    for (unsigned by = 0; by < sy; ++by)
      for (unsigned bz = 0; bz < sz; ++bz) {
        const openvdb::Coord c((origin_[0] + int(bx)) * kDim, (origin_[1] + int(by)) * kDim,
                               (origin_[2] + int(bz)) * kDim);
        Source& s = source(bx, by, bz);
        const auto* leaf = tree.probeConstLeaf(c);
        s.leaf = leaf ? leaf->buffer().data() : nullptr;
        s.value = leaf ? 0.0f : tree.getValue(c);
      }

  // A block whose own and padding values all come from tiles of one value shares a constant
  // block; every other block is stored.
  entries_.resize(size_t(nx) * ny * nz);
  std::vector<long> slot(entries_.size(), -1);  // stored block number, or -1 for a constant
  std::map<float, size_t> constant_of;
  for (unsigned bx = 0; bx < nx; ++bx)
    for (unsigned by = 0; by < ny; ++by)
      for (unsigned bz = 0; bz < nz; ++bz) {
        const Source& s0 = source(bx, by, bz);
        bool constant = true;
        for (int n = 0; n < 8 && constant; ++n) {
          const Source& s = source(bx + (n >> 2), by + ((n >> 1) & 1), bz + (n & 1));
          constant = !s.leaf && s.value == s0.value;
        }
        const size_t e = (size_t(bx) * ny + by) * nz + bz;
        if (constant) {
          constant_of.emplace(s0.value, 0);
          for (float& l : entries_[e].lower) l = s0.value;
        } else {
          slot[e] = long(stored_++);
        }
      }
  size_t next = stored_;
  for (auto& [value, index] : constant_of) index = next++;
  check(double(next) * kStride < 2147483647.0, "level set: too many values for the block table");
  values_.assign(next * kStride, 0.0f);
  for (const auto& [value, index] : constant_of)
    std::fill_n(values_.begin() + long(index * kStride), kStride, value);

  std::vector<float> cube(size_t(kPad) * kPad * kPad);
  for (unsigned bx = 0; bx < nx; ++bx)
    for (unsigned by = 0; by < ny; ++by)
      for (unsigned bz = 0; bz < nz; ++bz) {
        const size_t e = (size_t(bx) * ny + by) * nz + bz;
        Entry& entry = entries_[e];
        if (slot[e] < 0) {
          entry.first = uint32_t(constant_of.at(entry.lower[0]) * kStride);
          continue;
        }
        entry.first = uint32_t(size_t(slot[e]) * kStride);
        // The block's 9^3 values, x major, z minor; then written out stencil by stencil.
        for (int x = 0; x < kPad; ++x)
          for (int y = 0; y < kPad; ++y)
            for (int z = 0; z < kPad; ++z) {
              const Source& s = source(bx + unsigned(x >> kLog), by + unsigned(y >> kLog), bz + unsigned(z >> kLog));
              cube[size_t((x * kPad + y) * kPad + z)] =
                  s.leaf ? s.leaf[((x & 7) << 6) | ((y & 7) << 3) | (z & 7)] : s.value;
            }
        const auto at = [&](int x, int y, int z) { return cube[size_t((x * kPad + y) * kPad + z)]; };
        float* out = values_.data() + entry.first;
        for (int x = 0; x < kDim; ++x)
          for (int y = 0; y < kDim; ++y)
            for (int z = 0; z < kPad; ++z) {
              float* q = out + (x * kDim + y) * kColumn + 4 * z;
              q[0] = at(x, y, z);
              q[1] = at(x + 1, y, z);
              q[2] = at(x, y + 1, z);
              q[3] = at(x + 1, y + 1, z);
            }
        // Sub-cell bases 4c .. 4c + 3 along an axis read values 4c .. 4c + 4.
        for (int c = 0; c < 8; ++c) {
          const int x0 = (c >> 2) * 4, y0 = ((c >> 1) & 1) * 4, z0 = (c & 1) * 4;
          float least = at(x0, y0, z0), largest = 0;
          for (int x = x0; x <= x0 + 4; ++x)
            for (int y = y0; y <= y0 + 4; ++y)
              for (int z = z0; z <= z0 + 4; ++z) {
                const float v = at(x, y, z);
                least = std::min(least, v);
                largest = std::max(largest, std::abs(v));
              }
          // Each of the interpolation's seven blends rounds by at most an ulp or two of the
          // largest corner; the margin is far above their sum and far below a voxel. Stencils
          // of the background alone interpolate it exactly, and keep it as their bound: the
          // union skips a muscle whose bound is not below the far distance.
          entry.lower[c] = least >= outside_ ? least : least - largest * 0x1p-16f;
        }
      }
}

double LevelSet::voxel_size() const { return impl_->dx; }
double LevelSet::exterior_width() const { return impl_->band; }

double LevelSet::memory_bytes() const {
  return impl_ ? double(impl_->grid->memUsage()) + double(impl_->table.memory_bytes()) : 0.0;
}
Box3 LevelSet::bounds() const { return impl_->bounds; }
Box3 LevelSet::surface_bounds() const { return impl_->surface; }

double LevelSet::volume() const {
  // Heaviside smoothed over one voxel: each voxel contributes the fraction of it inside.
  const double dx = impl_->dx;
  double sum = 0;
  for (auto it = impl_->grid->tree().cbeginValueAll(); it; ++it) {
    const double frac = std::clamp(0.5 - double(*it) / dx, 0.0, 1.0);
    if (frac > 0) sum += frac * double(it.getVoxelCount());
  }
  return sum * dx * dx * dx;
}

double LevelSet::value(const Vec3& local) const {
  const Vec3 ip = local / impl_->dx;
  return trilinear(impl_->table, ip.x(), ip.y(), ip.z(), nullptr);
}

void LevelSet::query(const Positions& local, VecX& distance, Positions& gradient) const {
  distance.resize(local.rows());
  gradient.resize(local.rows(), 3);
  const double inv = 1.0 / impl_->dx;
  tbb::parallel_for(tbb::blocked_range<long>(0, local.rows(), 1024),
                    [&](const tbb::blocked_range<long>& r) {
                      for (long i = r.begin(); i < r.end(); ++i) {
                        float g[3];
                        const Vec3 ip = local.row(i).transpose() * inv;
                        distance[i] = trilinear(impl_->table, ip.x(), ip.y(), ip.z(), g);
                        gradient.row(i) = Vec3(g[0], g[1], g[2]) * inv;  // index-space slope / dx
                      }
                    });
}

void LevelSet::polygonise(Positions& vertices, Triangles& triangles, double iso) const {
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> tris;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*impl_->grid, points, tris, quads, iso, 0.0);
  to_triangles(points, tris, quads, vertices, triangles);
}

void contour_field(const std::function<void(const Positions&, VecX&)>& batch_field,
                   const Box3& bounds, double voxel_size, double iso, Positions& vertices,
                   Triangles& triangles) {
  check(voxel_size > 0, "contour: voxel size must be positive");
  check(!bounds.empty(), "contour: empty bounds");
  ensure_openvdb();
  const IndexBox ib = index_box(bounds.padded(2 * voxel_size), voxel_size);
  auto grid = sample_grid(batch_field, ib, voxel_size, 1e30f);
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> tris;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*grid, points, tris, quads, iso, 0.0);
  check(!points.empty(), "contour: no surface at iso value " + std::to_string(iso));
  to_triangles(points, tris, quads, vertices, triangles);
}

}  // namespace leman::implicit
