// The skin's joint checks, per frame: triangle pairs through each other (exact), the deepest
// point of any skin triangle inside a muscle, and how far the skin moves while the posture is
// still. Every bake records them; `leman check` computes them for any bake folder.
#pragma once
#include <string>
#include <vector>

#include "document/scene.h"
#include "implicit/union_query.h"
#include "rig/rig.h"

namespace leman::model {

struct SurfaceCheckOptions {
  /// Largest spacing (m) of the samples on each triangle; 0: half the muscles' voxel.
  double spacing = 0;
};

/// One frame's checks of the skin at positions `x`.
struct FrameCheck {
  /// Pairs of skin triangles that share no vertex and intersect (exact predicates).
  int self_intersections = 0;
  /// Depth (m) of the deepest point of a skin triangle inside a muscle, 0 if none is inside;
  /// triangles with at least one free vertex.
  double surface_penetration = 0;
  /// The same for triangles whose every vertex is pinned (held by their link, not simulated).
  double pinned_surface_penetration = 0;
  int deepest_triangle = -1;  ///< where surface_penetration is, -1 if 0
  int deepest_muscle = -1;
};

/// Checks the skin `x` with `triangles` against `muscles` placed for that frame. `pin_link` (a
/// joint per vertex, -1 when free; may be null) tells which triangles are pinned. Every triangle
/// that could reach inside a muscle is sampled on a barycentric grid no coarser than
/// `options.spacing`; the others are ruled out by their corners' distances (the distance
/// changes by at most as much as the point moves). Throws Error for a bad index or a non-finite
/// position.
FrameCheck check_frame(const Positions& x, const Triangles& triangles, const VecXi* pin_link,
                       const implicit::UnionQuery& muscles, const SurfaceCheckOptions& options = {});

/// The largest ratio of a skin triangle's area at `x` to its area at `rest` (same triangles),
/// over the triangles with at least one free vertex (`pin_link` as for check_frame(); may be
/// null); 1 for an unstretched skin, 0 when there are no such triangles. Rest triangles of no
/// area are skipped. Throws Error when the two position sets differ in size.
double largest_stretch(const Positions& x, const Positions& rest, const Triangles& triangles,
                       const VecXi* pin_link);

/// Whether the posture (every DOF, the root, every activation) is the same at times a and b.
bool same_posture(const Scene& scene, double a, double b);

/// Largest vertex motion (m) between two frames of the same skin.
double largest_motion(const Positions& a, const Positions& b);

/// The bars a bake is held to: no self-intersection; no triangle deeper than half a voxel inside
/// a muscle; less than 1 mm of motion per frame once a still posture has settled.
struct CheckBars {
  double surface_penetration = 0;  ///< m (half the voxel)
  double rest_motion = 0.001;      ///< m per frame
  double settle = 0.4;             ///< s: rest motion counts from this long into a still spell
};

}  // namespace leman::model
