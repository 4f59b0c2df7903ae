// mesh/: triangle meshes and what is done to them (files, checks, remeshing, picking); uses core,
// and CGAL and Embree live only in this folder. This header: meshes as plain Eigen arrays,
// measures, topology checks and cleaning.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "core/types.h"

namespace leman::mesh {

/// Limits of a mesh read from a file (docs/reliability.md): coordinates (m) and sizes.
constexpr double kMaxCoordinate = 1e9;
constexpr size_t kMaxMeshVertices = 10'000'000;
constexpr size_t kMaxMeshTriangles = 20'000'000;

struct TriMesh {
  Positions vertices;   ///< world units
  Triangles triangles;  ///< counter-clockwise seen from outside
};

/// Per-vertex area: one third of the area of each incident triangle (m^2).
VecX vertex_areas(const Positions& v, const Triangles& f);
/// Area-weighted unit vertex normals.
Positions vertex_normals(const Positions& v, const Triangles& f);
/// Total surface area and enclosed (signed) volume.
double surface_area(const Positions& v, const Triangles& f);
double enclosed_volume(const Positions& v, const Triangles& f);

/// Unique undirected edges (i < j), sorted.
std::vector<std::pair<int, int>> unique_edges(const Triangles& f);
/// For each interior edge, the two vertices opposite it (for bending springs).
std::vector<std::pair<int, int>> opposite_vertex_pairs(const Triangles& f);

/// Empty when the mesh is a closed, consistently oriented 2-manifold (every edge used by exactly two
/// triangles in opposite directions, no non-manifold vertex); otherwise the first reason it is not.
std::optional<std::string> closed_manifold_problem(const Positions& v, const Triangles& f);

struct CleanReport {
  int degenerate_removed = 0;
  int components_dropped = 0;
  int unreferenced_removed = 0;
};

/// Removes degenerate and duplicate triangles, keeps the largest connected component, drops
/// unreferenced vertices and orients the mesh outward. Throws Error if nothing is left.
CleanReport clean(TriMesh& m);

/// Renumbers the vertices along a Morton (Z-order) curve so that neighbours in space are
/// neighbours in memory (cache-friendly queries and solves); triangles are remapped and sorted.
void reorder_spatially(TriMesh& m);

/// Connected components by shared vertices: a label per triangle, returns the count.
int triangle_components(const Triangles& f, int vertex_count, std::vector<int>& label);

}  // namespace leman::mesh
