// Live sculpting of one muscle's level set: dabs applied in place on a private copy, immutable
// snapshots published cheaply for the threads that read the muscle meanwhile, and the changed
// region reported so that only that part is re-polygonised.
#pragma once
#include <memory>
#include <vector>

#include "implicit/brush.h"
#include "implicit/level_set.h"

namespace leman::implicit {

/// What a session refuses, sized before anything is allocated.
struct SculptLimits {
  double max_radius_voxels = 1000;  ///< a brush radius over this many voxels is refused
  long max_region_voxels =
      8'000'000;  ///< a dab reading more voxels than this is refused (~32 MB a buffer)
};

/// The voxels changed since the last take_change(): their bounding box (voxel indices,
/// inclusive) and the 8^3 blocks (voxel >> 3) holding them or reading them as padding.
struct SculptChange {
  Eigen::Vector3i lo = Eigen::Vector3i::Zero(), hi = Eigen::Vector3i::Constant(-1);
  bool empty() const { return (hi.array() < lo.array()).any(); }
  /// The box in the level set's frame (m), padded by a voxel.
  Box3 bounds(double voxel_size) const;
};

/// A sculpting session on one level set. Not thread safe itself (one thread sculpts); the
/// snapshots it publishes are immutable LevelSets that any thread may read while it goes on.
///   SculptSession s(muscle);
///   s.begin_stroke(settings, symmetry);
///   for each frame: for (const Dab& d : new_dabs) s.dab(d); LevelSet now = s.publish();
///   s.end_stroke();            // one stroke is one undo step: keep publish() or finish()
///   LevelSet done = s.finish();
class SculptSession {
 public:
  /// Starts from `start` (left untouched). Throws Error when it is not valid.
  explicit SculptSession(const LevelSet& start, const SculptLimits& limits = {});
  ~SculptSession();
  SculptSession(const SculptSession&) = delete;
  SculptSession& operator=(const SculptSession&) = delete;

  /// Starts a stroke with one brush; its dabs (and their mirror images) follow. Throws Error for
  /// bad settings, a radius over the limit, or a stroke already under way.
  void begin_stroke(const BrushSettings& brush, const Symmetry& symmetry = {});
  /// Applies a dab and its mirror images, in place. Throws Error outside a stroke, for a
  /// pressure outside (0, 1] or a dab whose region would exceed the limits (nothing changes).
  void dab(const Dab& dab);
  void dabs(const std::vector<Dab>& dabs);
  void end_stroke();
  bool in_stroke() const;

  /// An immutable snapshot of the level set now. Its block table shares every block the dabs
  /// since the previous snapshot did not touch; its grid is made only if asked for (volume,
  /// polygonise, files). Bounds only grow during a session. Returns the previous snapshot when
  /// nothing changed.
  LevelSet publish();
  /// The changes since the previous call (or the start).
  SculptChange take_change();
  /// Ends the session: the final level set, its bounds exact and its tree pruned. Throws Error
  /// when the sculpt left no surface. The session cannot be used after.
  LevelSet finish();

  const LevelSet& start() const;
  double voxel_size() const;
  /// Voxels written by the dabs so far (for statistics).
  long voxels_written() const;

 private:
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace leman::implicit
