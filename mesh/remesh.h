// Remeshing of closed triangle meshes (CGAL stays behind this header).
#pragma once
#include "mesh/tri_mesh.h"

namespace leman::mesh {

struct RemeshOptions {
  double edge_length = 0.008;  ///< target edge length (m)
  int iterations = 3;          ///< split / collapse / flip / smooth rounds
};

/// Shape statistics of a triangle mesh.
struct MeshQuality {
  double min_angle_deg = 0;   ///< smallest triangle angle
  double edge_mean = 0;       ///< mean edge length (m)
  double edge_min = 0, edge_max = 0;
  double edge_cv = 0;         ///< coefficient of variation of the edge lengths
};

MeshQuality mesh_quality(const Positions& v, const Triangles& f);

/// Isotropic remeshing (Botsch & Kobbelt 2004, CGAL's implementation) to `edge_length`.
/// The input must be a closed manifold and is not modified. Throws Error for a bad target or input.
TriMesh isotropic_remesh(const TriMesh& in, const RemeshOptions& options);

}  // namespace leman::mesh
