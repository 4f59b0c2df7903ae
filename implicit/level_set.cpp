// Building, measuring and polygonising level sets (OpenVDB).
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>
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
                                    const IndexBox& ib, double dx, float clamp,
                                    bool exterior_only = false) {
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
    // exterior_only: the interior keeps its distances and the exterior past the band stays the
    // (inactive) background.
    const double lowest = exterior_only ? -std::numeric_limits<double>::max() : -double(clamp);
    const float v = float(std::clamp(values[idx], lowest, double(clamp)));
    if (exterior_only && v >= clamp) continue;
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
  if (!options.rebuild) {
    auto grid = sample_grid(batch, ib, dx, float(band), true);
    grid->tree().prune();
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    check(grid->activeVoxelCount() > 0, "level set: the field has no surface in its bounds");
    return wrap_grid(grid);
  }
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

const float* GridBlocks::leaf(int bx, int by, int bz, float& value) const {
  const openvdb::Coord c(bx * BlockTable::kDim, by * BlockTable::kDim, bz * BlockTable::kDim);
  const FloatLeaf* leaf = acc_.probeConstLeaf(c);
  if (leaf) return leaf->buffer().data();
  value = acc_.getValue(c);
  return nullptr;
}

bool GridBlocks::extent(BlockCoord& lo, BlockCoord& hi) const {
  const auto& tree = grid_.constTree();
  const float outside = grid_.background();
  // Blocks holding every leaf and every tile that is not the background; outside them every
  // value is the background.
  openvdb::CoordBBox box;
  auto tiles = tree.cbeginValueAll();
  tiles.setMaxDepth(openvdb::FloatTree::ValueAllCIter::LEAF_DEPTH - 1);  // tiles only
  for (; tiles; ++tiles)
    if (*tiles != outside) box.expand(tiles.getBoundingBox());
  for (auto it = tree.cbeginLeaf(); it; ++it) box.expand(it->getNodeBoundingBox());
  if (box.empty()) return false;
  for (int a = 0; a < 3; ++a) {
    lo[size_t(a)] = box.min()[a] >> BlockTable::kLog;
    hi[size_t(a)] = box.max()[a] >> BlockTable::kLog;
  }
  return true;
}

LevelSet::Impl::Impl(openvdb::FloatGrid::Ptr g) : table(GridBlocks(*g)), grid_(std::move(g)) {}

LevelSet::Impl::Impl(const Impl& previous, const openvdb::FloatGrid& current,
                     const std::vector<BlockCoord>& dirty, std::shared_ptr<const GridDelta> delta)
    : dx(previous.dx),
      band(previous.band),
      bounds(previous.bounds),
      surface(previous.surface),
      table(previous.table, GridBlocks(current), dirty),
      delta_(std::move(delta)) {}

const openvdb::FloatGrid& LevelSet::Impl::grid() const {
  if (!delta_) return *grid_;
  std::call_once(made_, [this] {
    auto grid = delta_->base->deepCopy();
    for (const auto& leaf : delta_->leaves) grid->tree().addLeaf(new FloatLeaf(*leaf));
    grid_ = grid;
  });
  return *grid_;
}

const BlockTable& block_table(const LevelSet& level_set) {
  check(level_set.valid(), "level set: empty");
  return level_set.impl().table;
}

double LevelSet::voxel_size() const { return impl_->dx; }
double LevelSet::exterior_width() const { return impl_->band; }

double LevelSet::memory_bytes() const {
  return impl_ ? double(impl_->grid().memUsage()) + double(impl_->table.memory_bytes()) : 0.0;
}
Box3 LevelSet::bounds() const { return impl_->bounds; }
Box3 LevelSet::surface_bounds() const { return impl_->surface; }

double LevelSet::volume() const {
  // Heaviside smoothed over one voxel: each voxel contributes the fraction of it inside.
  const double dx = impl_->dx;
  double sum = 0;
  for (auto it = impl_->grid().tree().cbeginValueAll(); it; ++it) {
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
  openvdb::tools::volumeToMesh(impl_->grid(), points, tris, quads, iso, 0.0);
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
