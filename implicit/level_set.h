// implicit/: muscle fields, their level sets, union queries, contouring and sculpting; uses core,
// and OpenVDB lives only in this folder. This header: a muscle's narrow-band signed-distance level
// set in its own rest frame; callers see Eigen arrays and batch queries only, never the grid.
#pragma once
#include <functional>
#include <memory>

#include "core/types.h"

namespace leman::implicit {

/// Signed field in the local frame, negative inside, close to a distance near its zero level.
using FieldFn = std::function<double(const Vec3&)>;

struct LevelSetOptions {
  double voxel_size = 0.004;      ///< world units (m)
  double exterior_width = 0.016;  ///< narrow band outside the surface, world units
  /// Rebuild a true signed distance from the sampled field's zero level. Off: the field is
  /// taken as it is, already a distance (a sphere's, a capsule's), sampled at every voxel of its
  /// bounds with the exterior clamped to the band: faster, and exactly as symmetric as the field.
  bool rebuild = true;
};

/// Immutable signed-distance level set (negative inside, interior filled so the sign and the
/// gradient are defined everywhere inside). Copies share the grid.
class LevelSet {
 public:
  LevelSet() = default;

  /// Samples `field` over `local_bounds` (padded by the band) and rebuilds a true signed distance
  /// to its zero level (see LevelSetOptions::rebuild). Throws Error for a non-positive voxel
  /// size or an empty surface.
  static LevelSet from_field(const FieldFn& field, const Box3& local_bounds,
                             const LevelSetOptions& options);

  bool valid() const { return impl_ != nullptr; }
  /// True when both hold the very same grid (a copy of one another, not rebuilt).
  bool shares(const LevelSet& o) const { return impl_ && impl_ == o.impl_; }
  double voxel_size() const;
  double exterior_width() const;
  /// Bounds of the stored band in the local frame (world units).
  Box3 bounds() const;
  /// Bounds of the surface itself (the voxels at or below zero), local frame, padded by a voxel.
  Box3 surface_bounds() const;
  /// Enclosed volume (m^3), from the voxels inside (trilinear-free count, accurate to ~1 voxel
  /// layer).
  double volume() const;
  /// Signed distance (world units) at a local point, trilinear; clamped to the band outside.
  double value(const Vec3& local) const;
  /// Value and gradient (trilinear interpolant of the 8 corners) at local points.
  void query(const Positions& local, VecX& distance, Positions& gradient) const;
  /// Memory the level set holds (its grid and its block table), in bytes.
  double memory_bytes() const;
  /// Triangle mesh of the iso-surface (local frame).
  void polygonise(Positions& vertices, Triangles& triangles, double iso = 0.0) const;

  struct Impl;
  const Impl& impl() const { return *impl_; }
  /// Wraps a built grid (implicit/ internals only: Impl is defined in vdb_impl.h).
  static LevelSet from_impl(std::shared_ptr<const Impl> impl) {
    LevelSet ls;
    ls.impl_ = std::move(impl);
    return ls;
  }

 private:
  std::shared_ptr<const Impl> impl_;
};

/// Samples a signed field on a regular world grid over `bounds` (spacing `voxel_size`) and
/// returns the triangulated iso-surface at `iso`. Used to generate the skin from the muscles.
void contour_field(const std::function<void(const Positions&, VecX&)>& batch_field,
                   const Box3& bounds, double voxel_size, double iso, Positions& vertices,
                   Triangles& triangles);

}  // namespace leman::implicit
