#include "mesh/tri_mesh.h"

#include <gtest/gtest.h>

#include "core/error.h"

using namespace leman;
using namespace leman::mesh;

namespace {

// Unit cube [0,1]^3, 8 vertices, 12 outward triangles.
TriMesh cube(double offset = 0) {
  TriMesh m;
  m.vertices.resize(8, 3);
  for (int i = 0; i < 8; ++i)
    m.vertices.row(i) << (i & 1) + offset, ((i >> 1) & 1), ((i >> 2) & 1);
  m.triangles.resize(12, 3);
  m.triangles << 0, 2, 1, 1, 2, 3,  // z = 0
      4, 5, 6, 5, 7, 6,             // z = 1
      0, 1, 4, 1, 5, 4,             // y = 0
      2, 6, 3, 3, 6, 7,             // y = 1
      0, 4, 2, 2, 4, 6,             // x = 0
      1, 3, 5, 3, 7, 5;             // x = 1
  return m;
}

}  // namespace

TEST(TriMesh, AreasVolumeNormalsOfCube) {
  const TriMesh m = cube();
  EXPECT_NEAR(surface_area(m.vertices, m.triangles), 6.0, 1e-12);
  EXPECT_NEAR(enclosed_volume(m.vertices, m.triangles), 1.0, 1e-12);
  EXPECT_NEAR(vertex_areas(m.vertices, m.triangles).sum(), 6.0, 1e-12);
  const Positions n = vertex_normals(m.vertices, m.triangles);
  const Vec3 centre(0.5, 0.5, 0.5);
  for (long i = 0; i < 8; ++i) EXPECT_GT(Vec3(n.row(i)).dot(Vec3(m.vertices.row(i)) - centre), 0);
}

TEST(TriMesh, EdgesAndOppositePairs) {
  const TriMesh m = cube();
  EXPECT_EQ(unique_edges(m.triangles).size(), 18u);          // 12 + 6 diagonals
  EXPECT_EQ(opposite_vertex_pairs(m.triangles).size(), 18u);  // closed: every edge is interior
}

TEST(TriMesh, ClosedManifoldChecks) {
  TriMesh m = cube();
  EXPECT_FALSE(closed_manifold_problem(m.vertices, m.triangles).has_value());
  TriMesh hole = m;
  hole.triangles.conservativeResize(11, 3);
  auto p = closed_manifold_problem(hole.vertices, hole.triangles);
  ASSERT_TRUE(p.has_value());
  EXPECT_NE(p->find("boundary"), std::string::npos);
  TriMesh flipped = m;
  std::swap(flipped.triangles(0, 1), flipped.triangles(0, 2));
  EXPECT_TRUE(closed_manifold_problem(flipped.vertices, flipped.triangles).has_value());
  // Two cubes sharing one vertex: each edge is fine, the shared vertex is not a single fan.
  TriMesh two = m;
  const TriMesh other = cube(1.0);
  two.vertices.conservativeResize(16, 3);
  two.vertices.bottomRows(8) = other.vertices;
  two.triangles.conservativeResize(24, 3);
  two.triangles.bottomRows(12) = other.triangles.array() + 8;
  for (long t = 12; t < 24; ++t)
    for (int k = 0; k < 3; ++k)
      if (two.triangles(t, k) == 8) two.triangles(t, k) = 1;  // glue vertex 0 of the second to 1
  p = closed_manifold_problem(two.vertices, two.triangles);
  ASSERT_TRUE(p.has_value());
  EXPECT_NE(p->find("non-manifold"), std::string::npos);
}

TEST(TriMesh, CleanKeepsLargestComponentAndOrientsOutward) {
  TriMesh m = cube();
  // Inside-out copy plus a stray degenerate triangle and a tiny separate triangle.
  m.triangles.col(1).swap(m.triangles.col(2));
  m.vertices.conservativeResize(11, 3);
  m.vertices.row(8) << 5, 5, 5;
  m.vertices.row(9) << 5.1, 5, 5;
  m.vertices.row(10) << 5, 5.1, 5;
  m.triangles.conservativeResize(14, 3);
  m.triangles.row(12) << 8, 9, 10;
  m.triangles.row(13) << 0, 0, 1;
  const CleanReport r = clean(m);
  EXPECT_EQ(r.degenerate_removed, 1);
  EXPECT_EQ(r.components_dropped, 1);
  EXPECT_EQ(r.unreferenced_removed, 3);
  EXPECT_EQ(m.vertices.rows(), 8);
  EXPECT_EQ(m.triangles.rows(), 12);
  EXPECT_NEAR(enclosed_volume(m.vertices, m.triangles), 1.0, 1e-12);
  EXPECT_FALSE(closed_manifold_problem(m.vertices, m.triangles).has_value());
}

TEST(TriMesh, CleanOfNothingThrows) {
  TriMesh m;
  m.vertices = Positions::Zero(3, 3);
  m.triangles.resize(1, 3);
  m.triangles << 0, 1, 2;  // zero area
  EXPECT_THROW(clean(m), Error);
}

TEST(TriMesh, SpatialReorderKeepsTheSurface) {
  TriMesh m = cube();
  const double vol = enclosed_volume(m.vertices, m.triangles);
  const auto edges = unique_edges(m.triangles).size();
  reorder_spatially(m);
  EXPECT_NEAR(enclosed_volume(m.vertices, m.triangles), vol, 1e-12);  // orientation kept
  EXPECT_EQ(unique_edges(m.triangles).size(), edges);
  EXPECT_FALSE(closed_manifold_problem(m.vertices, m.triangles).has_value());
  // Morton order of the unit cube's corners: (0,0,0) first, (1,1,1) last.
  EXPECT_EQ(Vec3(m.vertices.row(0)), Vec3(0, 0, 0));
  EXPECT_EQ(Vec3(m.vertices.row(7)), Vec3(1, 1, 1));
}
