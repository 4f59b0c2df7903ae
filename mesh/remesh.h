// Remeshing of closed triangle meshes (CGAL stays behind this header).
#pragma once
#include "core/progress.h"
#include "mesh/tri_mesh.h"

namespace leman::mesh {

struct RemeshOptions {
  double edge_length = 0.008;  ///< target edge length (m)
  int iterations = 3;          ///< split / collapse / flip / smooth rounds
  /// Rounds of edge-length equalisation (tangential spring relaxation projected back onto the
  /// input, each followed by a split / collapse pass) that tighten the spread of edge lengths.
  int equalise_rounds = 3;
  ProgressFn progress;         ///< fraction done; return false to cancel (throws Cancelled)
};

/// Shape statistics of a triangle mesh.
struct MeshQuality {
  double min_angle_deg = 0;   ///< smallest triangle angle
  double edge_mean = 0;       ///< mean edge length (m)
  double edge_min = 0, edge_max = 0;
  double edge_cv = 0;         ///< coefficient of variation of the edge lengths
};

MeshQuality mesh_quality(const Positions& v, const Triangles& f);

/// Fraction of edges whose length lies within [lo, hi] x target.
double edges_within(const Positions& v, const Triangles& f, double target, double lo = 0.8,
                    double hi = 1.33);

/// Estimated triangle count of an isotropic remesh of a surface of `area` to `edge_length`.
double remesh_triangle_estimate(double area, double edge_length);

/// Isotropic remeshing (Botsch & Kobbelt 2004, CGAL's implementation) to `edge_length`, then
/// edge-length equalisation. The input must be a closed manifold and is not modified. Throws Error
/// for a bad target, an absurd resulting size (checked before any work) or a bad input.
TriMesh isotropic_remesh(const TriMesh& in, const RemeshOptions& options);

/// Loop subdivision (`levels` times, 4^levels the triangles; CGAL's implementation): a smooth
/// limit surface that shrinks slightly into convex regions. Same guard rails as isotropic_remesh.
TriMesh loop_subdivide(const TriMesh& in, int levels, const ProgressFn& progress = {});

/// True when two non-adjacent triangles intersect (CGAL's exact self-intersection test).
bool self_intersects(const TriMesh& m);

}  // namespace leman::mesh
