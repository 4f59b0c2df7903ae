#include "mesh/remesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "core/error.h"
#include "mesh/closest.h"
#include "tests/mesh/shapes.h"

using namespace leman;
using namespace leman::mesh;

namespace {

using shapes::sphere;

RemeshOptions opts(double edge, int iterations) {
  RemeshOptions o;
  o.edge_length = edge;
  o.iterations = iterations;
  return o;
}

}  // namespace

TEST(Remesh, ReachesTheTargetEdgeLengthAndStaysClosed) {
  const TriMesh in = sphere(3);
  const double target = 0.08;
  const TriMesh out = isotropic_remesh(in, opts(target, 5));
  EXPECT_FALSE(closed_manifold_problem(out.vertices, out.triangles).has_value());
  int within = 0, total = 0;
  for (auto [a, b] : unique_edges(out.triangles)) {
    const double l = (out.vertices.row(a) - out.vertices.row(b)).norm();
    within += l >= 0.8 * target && l <= 1.33 * target;
    ++total;
  }
  EXPECT_GE(double(within) / total, 0.95);  // the bar; measured 99 % with equalisation
  EXPECT_DOUBLE_EQ(edges_within(out.vertices, out.triangles, target), double(within) / total);
  EXPECT_FALSE(self_intersects(out));
  EXPECT_NEAR(surface_area(out.vertices, out.triangles), surface_area(in.vertices, in.triangles), 0.02 * 4 * M_PI);
  const MeshQuality q = mesh_quality(out.vertices, out.triangles);
  EXPECT_GT(q.min_angle_deg, 15.0);
  EXPECT_NEAR(q.edge_mean, target, 0.15 * target);
}

TEST(Remesh, RefusesBadTargetsAndOpenMeshes) {
  const TriMesh in = sphere(1);
  EXPECT_THROW(isotropic_remesh(in, opts(0.0, 3)), Error);
  EXPECT_THROW(isotropic_remesh(in, opts(1e-5, 3)), Error);  // ~1e11 triangles: refused up front
  TriMesh open = in;
  open.triangles.conservativeResize(open.triangles.rows() - 1, 3);
  EXPECT_THROW(isotropic_remesh(open, opts(0.3, 3)), Error);
}

TEST(Remesh, StaysOnTheInputSurfaceAndHoldsTheBarWhenCoarsening) {
  const TriMesh in = sphere(5);  // dense input (edges ~0.05), coarsened like a contoured skin
  const double target = 0.12;
  const TriMesh out = isotropic_remesh(in, opts(target, 5));
  EXPECT_GE(edges_within(out.vertices, out.triangles, target), 0.95);
  EXPECT_FALSE(closed_manifold_problem(out.vertices, out.triangles).has_value());
  EXPECT_FALSE(self_intersects(out));
  const ClosestPoint surface(in.vertices, in.triangles);
  EXPECT_LT(distance_to_surface(out.vertices, surface).max, 1e-9);
}

TEST(Remesh, ReportsProgressAndCancelsWithoutTouchingTheInput) {
  const TriMesh in = sphere(3);
  const TriMesh copy = in;
  RemeshOptions o = opts(0.1, 4);
  std::vector<double> seen;
  o.progress = [&](double f, const std::string&) {
    seen.push_back(f);
    return true;
  };
  isotropic_remesh(in, o);
  ASSERT_GE(seen.size(), 5u);
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_EQ(seen.back(), 1.0);
  int calls = 0;
  o.progress = [&](double, const std::string&) { return ++calls < 3; };
  EXPECT_THROW(isotropic_remesh(in, o), Cancelled);
  EXPECT_EQ(calls, 3);
  EXPECT_EQ(in.vertices, copy.vertices);
  EXPECT_EQ(in.triangles, copy.triangles);
}

TEST(Remesh, LoopSubdivisionQuadruplesTheTrianglesAndStaysClosed) {
  const TriMesh in = sphere(2);
  const TriMesh out = loop_subdivide(in, 2);
  EXPECT_EQ(out.triangles.rows(), 16 * in.triangles.rows());
  EXPECT_FALSE(closed_manifold_problem(out.vertices, out.triangles).has_value());
  EXPECT_FALSE(self_intersects(out));
  // The limit surface lies inside the convex control mesh but close to it.
  for (long i = 0; i < out.vertices.rows(); ++i) {
    EXPECT_LT(out.vertices.row(i).norm(), 1.0);
    EXPECT_GT(out.vertices.row(i).norm(), 0.85);
  }
  EXPECT_THROW(loop_subdivide(in, 0), Error);
  EXPECT_THROW(loop_subdivide(in, 9), Error);  // refused before any work
}

TEST(Remesh, SelfIntersectionIsFound) {
  TriMesh a = sphere(1), b = sphere(1);
  b.vertices.col(0).array() += 0.5;  // two overlapping spheres in one mesh
  TriMesh both;
  both.vertices.resize(a.vertices.rows() * 2, 3);
  both.vertices << a.vertices, b.vertices;
  both.triangles.resize(a.triangles.rows() * 2, 3);
  both.triangles << a.triangles, (b.triangles.array() + int(a.vertices.rows())).matrix();
  EXPECT_TRUE(self_intersects(both));
  EXPECT_FALSE(self_intersects(a));
}
