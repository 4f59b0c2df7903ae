#include "mesh/untangle.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/error.h"
#include "mesh/self_intersections.h"

namespace leman::mesh {

UntangleReport untangle(TriMesh& m, const UntangleOptions& opt) {
  check(opt.step > 0 && std::isfinite(opt.step), "untangle: the step must be a positive length");
  check(opt.max_rounds >= 0, "untangle: max_rounds must not be negative");
  UntangleReport rep;
  const long n = m.vertices.rows();
  std::vector<std::vector<int>> ring(static_cast<size_t>(n));
  for (const auto& [a, b] : unique_edges(m.triangles)) {
    ring[size_t(a)].push_back(b);
    ring[size_t(b)].push_back(a);
  }
  const Positions start = m.vertices;
  std::vector<char> moved(static_cast<size_t>(n), 0);
  SelfIntersections found = find_self_intersections(m.vertices, m.triangles);
  rep.pairs_before = int(found.count());
  while (found.count() > 0 && rep.rounds < opt.max_rounds) {
    ++rep.rounds;
    std::vector<char> hit(static_cast<size_t>(n), 0), region(static_cast<size_t>(n), 0);
    for (const auto& [s, t] : found.pairs)
      for (int k = 0; k < 3; ++k) hit[size_t(m.triangles(s, k))] = hit[size_t(m.triangles(t, k))] = 1;
    for (long v = 0; v < n; ++v)
      if (hit[size_t(v)]) {
        region[size_t(v)] = 1;
        for (int w : ring[size_t(v)]) region[size_t(w)] = 1;
      }
    const Positions normal = vertex_normals(m.vertices, m.triangles);
    Positions next = m.vertices;
    for (long v = 0; v < n; ++v) {
      if (!region[size_t(v)] || ring[size_t(v)].empty()) continue;
      Vec3 mean = Vec3::Zero();
      for (int w : ring[size_t(v)]) mean += Vec3(m.vertices.row(w));
      mean /= double(ring[size_t(v)].size());
      const Vec3 p = m.vertices.row(v);
      // The crossing vertices withdraw; their rings only follow, smoothed, so no spike is left.
      const Vec3 q = p + 0.5 * (mean - p) - (hit[size_t(v)] ? opt.step : 0.0) * Vec3(normal.row(v));
      next.row(v) = q.transpose();
      moved[size_t(v)] = 1;
    }
    m.vertices = next;
    found = find_self_intersections(m.vertices, m.triangles);
  }
  rep.pairs_after = int(found.count());
  for (long v = 0; v < n; ++v)
    if (moved[size_t(v)]) {
      ++rep.vertices_moved;
      rep.largest_move = std::max(rep.largest_move, (m.vertices.row(v) - start.row(v)).norm());
    }
  return rep;
}

}  // namespace leman::mesh
