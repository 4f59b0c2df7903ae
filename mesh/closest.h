// Closest points on a triangle mesh: an axis-aligned bounding-box tree over its triangles, for
// transferring attributes between meshes and measuring how far apart two surfaces are.
#pragma once
#include <vector>

#include "mesh/tri_mesh.h"

namespace leman::mesh {

struct SurfacePoint {
  long triangle = -1;           ///< triangle holding the closest point
  Vec3 point = Vec3::Zero();    ///< the closest point
  Vec3 bary = Vec3::Zero();     ///< its barycentric coordinates on that triangle (sum 1)
  double distance = 0;          ///< from the query point
};

class ClosestPoint {
 public:
  /// Builds the tree over a copy of the mesh. Throws Error for an empty mesh or a bad index.
  ClosestPoint(const Positions& vertices, const Triangles& triangles);

  /// The point of the surface nearest to p (ties go to the lower triangle index: deterministic).
  SurfacePoint closest(const Vec3& p) const;

  const Positions& vertices() const { return v_; }
  const Triangles& triangles() const { return f_; }

 private:
  struct Node {
    Box3 box;
    int left = -1, right = -1;  // children, or -1 for a leaf
    int begin = 0, end = 0;     // leaf: range in order_
  };
  int build(int begin, int end, std::vector<Vec3>& centres);
  Positions v_;
  Triangles f_;
  std::vector<int> order_;
  std::vector<Node> nodes_;
};

/// Closest point on triangle (a, b, c) to p, with barycentrics (Ericson, Real-Time Collision
/// Detection 5.1.5).
Vec3 closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, Vec3& bary);

/// Mean and largest distance from `points` to the surface.
struct SurfaceDistance {
  double mean = 0, max = 0;
};
SurfaceDistance distance_to_surface(const Positions& points, const ClosestPoint& surface);

}  // namespace leman::mesh
