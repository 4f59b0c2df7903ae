// Separating a closed surface where it passes through itself: the local repair a hole filled
// between two parts that touched (or any small crossing a remesh leaves) needs.
#pragma once
#include "mesh/tri_mesh.h"

namespace leman::mesh {

struct UntangleOptions {
  double step = 0;      ///< how far a crossing vertex moves into the surface per round (m), > 0
  int max_rounds = 40;  ///< rounds of search and move before giving up
};

struct UntangleReport {
  int pairs_before = 0;  ///< intersecting pairs (sharing no vertex) at the start
  int pairs_after = 0;   ///< and at the end: 0 when it succeeded
  int rounds = 0;        ///< rounds taken
  int vertices_moved = 0;
  double largest_move = 0;  ///< the farthest any vertex went from where it started (m)
};

/// Moves the vertices of every pair of triangles that cross (exact test, pairs sharing no vertex)
/// and of their one-rings: each round smooths them towards their neighbours and moves them
/// `step` against their normal, so two sheets facing each other through a crossing (the two
/// caps of a cut contact) both withdraw into their own side; rounds repeat until nothing crosses
/// or `max_rounds`. Only positions change, never the triangles. Deterministic. Throws Error for a
/// step that is not a positive length.
UntangleReport untangle(TriMesh& m, const UntangleOptions& options);

}  // namespace leman::mesh
