// Exact self-intersection tests of triangle meshes and soups: which triangles cross, touch or
// overlap, decided with exact predicates (CGAL's, behind this header).
#pragma once
#include <cstddef>
#include <utility>
#include <vector>

#include "core/types.h"

namespace leman::mesh {

/// Two triangle indices.
using TrianglePair = std::pair<int, int>;

struct SelfIntersections {
  /// Pairs (i < j) of triangles with no vertex index in common whose closed point sets meet
  /// (they cross, touch or overlap), sorted.
  std::vector<TrianglePair> pairs;
  /// Triangles whose corners are exactly collinear (zero area), sorted. They are not skipped:
  /// each is tested as the segment or point it is.
  std::vector<int> degenerate;
  size_t count() const { return pairs.size(); }
};

struct SelfIntersectionOptions {
  /// Threads for the search, each taking a slab of the mesh: 0 means one per hardware thread (at
  /// most 8), 1 runs in the caller's thread only. Meshes under 4000 triangles always use one. The
  /// result does not depend on it.
  int threads = 0;
};

/// Every pair of triangles that share no vertex and intersect, exactly (no tolerance: touching
/// counts). Pairs sharing a vertex are left out: neighbours always meet, and a real crossing of
/// the surface also shows up as pairs that share nothing. Vertices are shared by index only, so
/// coincident duplicate vertices make their triangles touch: weld a mesh first if it has seams.
/// Any soup is accepted (open, non-manifold, several parts, degenerate triangles). Deterministic.
/// Measured on a re-meshed sphere: 7 ms at 10k triangles and 63 ms at 95k on one thread, 4.5 and
/// 39 ms on two.
/// Throws Error for an index out of range or a non-finite coordinate (before any geometry).
SelfIntersections find_self_intersections(const Positions& vertices, const Triangles& triangles,
                                          const SelfIntersectionOptions& options = {});

/// Exact confirmation of candidate pairs from a caller's own broad phase: the candidates that do
/// intersect, in the order given. A pair with no common vertex intersects when the triangles'
/// closed point sets meet. Pairs that share vertices follow CGAL's rule for self-intersections:
/// sharing one vertex, they intersect when they also meet elsewhere; sharing an edge, when they
/// overlap (coplanar and on the same side of it: folded onto each other); sharing all three
/// corners, always. A degenerate triangle in a pair that shares a vertex counts as intersecting.
/// Throws Error for an index out of range, a triangle paired with itself, or a non-finite
/// coordinate of a triangle named.
std::vector<TrianglePair> confirm_intersections(const Positions& vertices,
                                                const Triangles& triangles,
                                                const std::vector<TrianglePair>& candidates);

}  // namespace leman::mesh
