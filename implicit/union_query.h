// Signed distance to the union of placed level sets (the muscle layer), for world points.
// The hot path of the simulation: batch queries, multi-threaded, deterministic.
#pragma once
#include <vector>

#include "core/types.h"
#include "implicit/level_set.h"

namespace leman::implicit {

/// One level set placed in the world by an affine map (world_from_local): rigid for muscles on
/// one link, stretched along its axis for a muscle spanning a joint. Under a non-rigid map the
/// distance is corrected to first order: d_world = d_local |g_local| / |A^-T g_local|.
struct Placed {
  LevelSet level_set;
  Aff3 world_from_local = Aff3::Identity();
};

/// Result of a single-point query.
struct UnionSample {
  double distance = 0;           ///< signed, world units; +band_width when far from every muscle
  Vec3 gradient = Vec3::Zero();  ///< outward normal direction (unit near the surface), 0 if far
  int which = -1;                ///< index of the nearest muscle, -1 when far from all
};

class UnionQuery {
 public:
  UnionQuery() = default;
  explicit UnionQuery(std::vector<Placed> placed);

  /// Moves the level sets (same count, same order); recomputes the world bounding boxes.
  void set_transforms(const std::vector<Aff3>& world_from_local);
  size_t size() const { return placed_.size(); }
  const Placed& placed(size_t i) const { return placed_[i]; }
  /// Distance reported for a point outside every muscle's band.
  double far_distance() const { return far_; }
  /// World bounds of all bands.
  Box3 bounds() const;

  /// The union at one point. With `blend` > 0 (m), the smooth union: where the two nearest
  /// muscles are within `blend` of each other their distances are blended (polynomial smooth
  /// minimum), so the distance rounds the crease between them and its gradient turns smoothly
  /// from one muscle's to the other's; elsewhere it is the least distance. The blended distance
  /// is never above the least one. `which` is the nearest muscle either way.
  UnionSample query(const Vec3& world, double blend = 0) const;
  /// Batch query; equal to calling query() per point, bit for bit. Multi-threaded (TBB).
  void query(const Positions& world, VecX& distance, Positions& gradient, VecXi& which, double blend = 0) const;
  /// The same for the first `count` rows of `world`, into the first `count` entries of the
  /// outputs. An output shorter than `count` is resized; a longer one keeps its size, so a
  /// caller that sizes its buffers once queries subsets without allocating.
  void query_rows(const Positions& world, long count, VecX& distance, Positions& gradient,
                  VecXi& which, double blend = 0) const;
  /// Every muscle whose signed distance at `world` is below `threshold` (m), each with its own
  /// distance and gradient; for resolving contacts in creases where muscles overlap.
  void near(const Vec3& world, double threshold, std::vector<UnionSample>& out) const;
  /// Closest points on the union's surface: p - d * n with the query's distance and unit normal
  /// (exact for points near the surface; a point far from every muscle maps to itself).
  void closest_points(const Positions& world, Positions& closest, VecXi& which) const;
  /// Distance only, for sampling grids.
  void distance(const Positions& world, VecX& distance) const;

  /// Queries eight points at a time with AVX2 when the processor has it (the default), or one
  /// at a time. Both compute in single precision and give the same results bit for bit; the
  /// switch lets tests and benchmarks compare them.
  void set_wide(bool on) { wide_requested_ = on; }
  /// Whether batch and single queries use the eight-wide kernel.
  bool wide() const;

  /// Per-member cache of the placement, used by the query kernels. The maps are written out
  /// row by row so every kernel evaluates them in the same order.
  struct Member {
    // In single precision, as the kernels compute.
    float index_from_world[12];  // world point to the level set's index space (voxel units), 3x4
    float gradient_to_world[9];  // index-space slope to world gradient: A^-T / dx, 3x3
    float inv_dx;
    float stretch_min;       // smallest singular value of world_from_local (1 when rigid)
    float stretch_max;       // largest
    bool rigid;
    const void* table;       // the level set's block table (implicit/vdb_impl.h)
  };
 private:
  void sample_rows(const Positions& world, long begin, long end, VecX& distance, Positions& gradient,
                   VecXi& which, float blend) const;
  float checked_blend(double blend) const;
  std::vector<Placed> placed_;
  std::vector<Member> members_;
  std::vector<Box3> world_boxes_;
  std::vector<float> box_lanes_;  // the world boxes in groups of four, for the batch kernel
  double far_ = 1.0;
  bool wide_requested_ = true;
};

}  // namespace leman::implicit
