#include "mesh/untangle.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "mesh/self_intersections.h"
#include "tests/mesh/shapes.h"

using namespace leman;
using namespace leman::mesh;

namespace {

// Two spheres of radius 1 as one mesh, their centres `gap` + 2 apart (negative: overlapping).
TriMesh two_spheres(double gap) {
  const TriMesh a = shapes::sphere(3);
  TriMesh m;
  const long n = a.vertices.rows(), t = a.triangles.rows();
  m.vertices.resize(2 * n, 3);
  m.triangles.resize(2 * t, 3);
  m.vertices.topRows(n) = a.vertices;
  m.vertices.bottomRows(n) = a.vertices;
  m.vertices.bottomRows(n).col(0).array() += 2 + gap;
  m.triangles.topRows(t) = a.triangles;
  m.triangles.bottomRows(t) = a.triangles.array() + int(n);
  return m;
}

}  // namespace

// Two caps pushed through each other (as the caps of a cut contact can be) withdraw until no
// pair crosses; only vertices near the crossing move, and the triangles stay as they were.
TEST(Untangle, CrossingSheetsWithdrawIntoTheirOwnSide) {
  TriMesh m = two_spheres(-0.08);
  const TriMesh before = m;
  const size_t crossing = find_self_intersections(m.vertices, m.triangles).count();
  ASSERT_GT(crossing, 0u);
  UntangleOptions o;
  o.step = 0.01;
  const UntangleReport r = untangle(m, o);
  EXPECT_EQ(r.pairs_before, int(crossing));
  EXPECT_EQ(r.pairs_after, 0);
  EXPECT_EQ(find_self_intersections(m.vertices, m.triangles).count(), 0u);
  EXPECT_GE(r.rounds, 1);
  EXPECT_EQ(m.triangles, before.triangles);
  // The overlap is 0.08: each side withdraws about half of it, not a great deal more.
  EXPECT_GT(r.largest_move, 0.02);
  EXPECT_LT(r.largest_move, 0.25);
  // Vertices far from the contact (x < 0.5 on the first sphere) are exactly where they were.
  int far = 0;
  for (long v = 0; v < before.vertices.rows() / 2; ++v)
    if (before.vertices(v, 0) < 0.5) {
      ++far;
      EXPECT_EQ(m.vertices.row(v), before.vertices.row(v)) << "vertex " << v;
    }
  EXPECT_GT(far, 100);
  EXPECT_LT(r.vertices_moved, int(before.vertices.rows()) / 4);
}

TEST(Untangle, ASurfaceThatDoesNotCrossIsLeftExactlyAsItIs) {
  TriMesh m = two_spheres(0.05);
  const TriMesh before = m;
  UntangleOptions o;
  o.step = 0.01;
  const UntangleReport r = untangle(m, o);
  EXPECT_EQ(r.pairs_before, 0);
  EXPECT_EQ(r.rounds, 0);
  EXPECT_EQ(r.vertices_moved, 0);
  EXPECT_EQ(m.vertices, before.vertices);
}

// A crossing too deep for the rounds allowed is reported, not hidden.
TEST(Untangle, ACrossingItCannotUndoIsReported) {
  TriMesh m = two_spheres(-0.5);
  UntangleOptions o;
  o.step = 0.001;
  o.max_rounds = 3;
  const UntangleReport r = untangle(m, o);
  EXPECT_GT(r.pairs_before, 0);
  EXPECT_GT(r.pairs_after, 0);
  EXPECT_EQ(r.rounds, 3);
  EXPECT_EQ(size_t(r.pairs_after), find_self_intersections(m.vertices, m.triangles).count());
  o.step = 0;
  EXPECT_THROW(untangle(m, o), Error);
  o.step = std::nan("");
  EXPECT_THROW(untangle(m, o), Error);
}
