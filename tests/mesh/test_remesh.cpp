#include "mesh/remesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "core/error.h"

using namespace leman;
using namespace leman::mesh;

namespace {

// An octahedron refined by midpoint subdivision and pushed onto the unit sphere.
TriMesh sphere(int levels) {
  TriMesh m;
  m.vertices.resize(6, 3);
  m.vertices << 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1;
  m.triangles.resize(8, 3);
  m.triangles << 0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5;
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    std::vector<Vec3> verts;
    for (long i = 0; i < m.vertices.rows(); ++i) verts.push_back(m.vertices.row(i));
    auto midpoint = [&](int a, int b) {
      const auto key = std::make_pair(std::min(a, b), std::max(a, b));
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      verts.push_back(((verts[size_t(a)] + verts[size_t(b)]) / 2).normalized());
      return mid[key] = int(verts.size()) - 1;
    };
    Triangles f(m.triangles.rows() * 4, 3);
    for (long t = 0; t < m.triangles.rows(); ++t) {
      const int a = m.triangles(t, 0), b = m.triangles(t, 1), c = m.triangles(t, 2);
      const int ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      f.row(4 * t) << a, ab, ca;
      f.row(4 * t + 1) << ab, b, bc;
      f.row(4 * t + 2) << ca, bc, c;
      f.row(4 * t + 3) << ab, bc, ca;
    }
    m.triangles = f;
    m.vertices.resize(long(verts.size()), 3);
    for (size_t i = 0; i < verts.size(); ++i) m.vertices.row(long(i)) = verts[i].transpose();
  }
  return m;
}

}  // namespace

TEST(Remesh, ReachesTheTargetEdgeLengthAndStaysClosed) {
  const TriMesh in = sphere(3);
  const double target = 0.08;
  const TriMesh out = isotropic_remesh(in, {target, 5});
  EXPECT_FALSE(closed_manifold_problem(out.vertices, out.triangles).has_value());
  int within = 0, total = 0;
  for (auto [a, b] : unique_edges(out.triangles)) {
    const double l = (out.vertices.row(a) - out.vertices.row(b)).norm();
    within += l >= 0.8 * target && l <= 1.33 * target;
    ++total;
  }
  EXPECT_GE(double(within) / total, 0.88);  // measured: 91 % after 5 rounds
  EXPECT_NEAR(surface_area(out.vertices, out.triangles), surface_area(in.vertices, in.triangles), 0.02 * 4 * M_PI);
  const MeshQuality q = mesh_quality(out.vertices, out.triangles);
  EXPECT_GT(q.min_angle_deg, 15.0);
  EXPECT_NEAR(q.edge_mean, target, 0.15 * target);
}

TEST(Remesh, RefusesBadTargetsAndOpenMeshes) {
  const TriMesh in = sphere(1);
  EXPECT_THROW(isotropic_remesh(in, {0.0, 3}), Error);
  EXPECT_THROW(isotropic_remesh(in, {1e-5, 3}), Error);  // ~1e11 triangles: refused up front
  TriMesh open = in;
  open.triangles.conservativeResize(open.triangles.rows() - 1, 3);
  EXPECT_THROW(isotropic_remesh(open, {0.3, 3}), Error);
}
