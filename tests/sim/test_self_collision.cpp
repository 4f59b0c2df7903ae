#include <gtest/gtest.h>

#include <cmath>

#include "mesh/self_intersections.h"
#include "sim/proximity.h"
#include "sim/self_collision.h"

namespace leman::model {
namespace {

// An n x n grid of squares of side `size` in the plane z = `z`, centred on the z axis.
void add_sheet(Positions& x, Triangles& t, int n, double size, double z) {
  const long base = x.rows();
  x.conservativeResize(base + (n + 1) * (n + 1), 3);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i)
      x.row(base + j * (n + 1) + i) = Vec3(size * (double(i) / n - 0.5), size * (double(j) / n - 0.5), z);
  const long tb = t.rows();
  t.conservativeResize(tb + 2 * n * n, 3);
  long k = tb;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int a = int(base) + j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      t.row(k++) = Eigen::RowVector3i(a, b, d);
      t.row(k++) = Eigen::RowVector3i(a, d, c);
    }
}

TEST(Proximity, PointTriangleDistanceIsTheClosestPoint) {
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(0, 1, 0);
  Vec3 w;
  EXPECT_NEAR(point_triangle_distance2(Vec3(0.2, 0.2, 0.5), a, b, c, w), 0.25, 1e-14);
  EXPECT_NEAR(w.sum(), 1.0, 1e-14);
  EXPECT_NEAR(w(1), 0.2, 1e-14);
  // Beyond the corner b the closest point is b itself.
  EXPECT_NEAR(point_triangle_distance2(Vec3(2, -1, 0), a, b, c, w), 2.0, 1e-14);
  EXPECT_NEAR(w(1), 1.0, 1e-14);
  // A degenerate (collinear) triangle is a segment.
  EXPECT_NEAR(point_triangle_distance2(Vec3(0.5, 1, 0), a, b, Vec3(2, 0, 0), w), 1.0, 1e-14);
}

TEST(Proximity, EdgeEdgeDistanceHandlesSkewAndParallelEdges) {
  double s = 0, t = 0;
  EXPECT_NEAR(edge_edge_distance2(Vec3(-1, 0, 0), Vec3(1, 0, 0), Vec3(0, -1, 0.3), Vec3(0, 1, 0.3), s, t), 0.09, 1e-14);
  EXPECT_NEAR(s, 0.5, 1e-12);
  EXPECT_NEAR(t, 0.5, 1e-12);
  EXPECT_NEAR(edge_edge_distance2(Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0.5, 0.2, 0), Vec3(3, 0.2, 0), s, t), 0.04, 1e-14);
}

TEST(Proximity, TimeOfImpactStopsBeforeTheCrossingAndNeverOvershoots) {
  // A point falling through a triangle from z = 1 to z = -1 meets it half way.
  const Vec3 x[4] = {Vec3(0.2, 0.2, 1), Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  const Vec3 d[4] = {Vec3(0, 0, -2), Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};
  const double sep = 1e-3;
  const double t = time_of_impact(PairKind::point_triangle, x, d, sep);
  EXPECT_GT(t, 0.4);
  EXPECT_LT(t, 0.5);
  Vec3 y[4];
  for (int i = 0; i < 4; ++i) y[i] = x[i] + t * d[i];
  EXPECT_GE(pair_distance(PairKind::point_triangle, y), sep * 0.999);
  // Moving beside the triangle, it never comes close: the whole step is free.
  const Vec3 far[4] = {Vec3(3, 3, 1), x[1], x[2], x[3]};
  EXPECT_EQ(time_of_impact(PairKind::point_triangle, far, d, sep), 1.0);
  // Two crossing edges moving through each other.
  const Vec3 e[4] = {Vec3(-1, 0, 0.5), Vec3(1, 0, 0.5), Vec3(0, -1, 0), Vec3(0, 1, 0)};
  const Vec3 de[4] = {Vec3(0, 0, -1), Vec3(0, 0, -1), Vec3::Zero(), Vec3::Zero()};
  const double te = time_of_impact(PairKind::edge_edge, e, de, sep);
  EXPECT_GT(te, 0.4);
  EXPECT_LT(te, 0.5);
}

// Two sheets 4 mm apart; the upper one is moved 12 mm down in one step, straight through the
// lower one. Continuous detection must stop it on its own side.
TEST(SelfCollision, AFastSheetCannotTunnelThroughAnother) {
  Positions x0(0, 3);
  Triangles t(0, 3);
  add_sheet(x0, t, 12, 0.1, 0.0);
  const long upper = x0.rows();
  add_sheet(x0, t, 12, 0.08, 0.004);
  ASSERT_EQ(mesh::find_self_intersections(x0, t).count(), 0u);
  Positions x = x0;
  for (long v = upper; v < x.rows(); ++v) x(v, 2) -= 0.012;
  // The unresolved step ends with the smaller sheet wholly below the other: nothing intersects
  // at the end of it, and only a continuous test sees the tunnelling.
  ASSERT_EQ(mesh::find_self_intersections(x, t).count(), 0u);

  SelfCollision sc(t, x0, std::vector<char>(size_t(x0.rows()), 0));
  SelfCollisionOptions o;
  o.thickness = 0.001;
  const SelfCollisionReport r = sc.resolve(x0, x, o);
  EXPECT_GT(r.impacts, 0);
  EXPECT_GT(r.stopped, 0);
  EXPECT_EQ(mesh::find_self_intersections(x, t).count(), 0u);
  // Every vertex of the upper sheet is still above the lower one, which lies at z = 0 or,
  // pushed by the contact, a little below it.
  double lowest_lower = 1;
  for (long v = 0; v < upper; ++v) lowest_lower = std::min(lowest_lower, x(v, 2));
  for (long v = upper; v < x.rows(); ++v) {
    ASSERT_GT(x(v, 2), lowest_lower) << "vertex " << v;
    ASSERT_TRUE(std::isfinite(x(v, 2)));
  }
  EXPECT_FALSE(sc.changed().empty());
}

TEST(SelfCollision, SheetsCloserThanTheThicknessArePushedApartAndFixedVerticesStay) {
  Positions x0(0, 3);
  Triangles t(0, 3);
  add_sheet(x0, t, 8, 0.05, 0.0);
  const long upper = x0.rows();
  add_sheet(x0, t, 8, 0.04, 0.003);
  std::vector<char> fixed(size_t(x0.rows()), 0);
  for (long v = 0; v < upper; ++v) fixed[size_t(v)] = 1;  // the lower sheet is pinned
  Positions x = x0;
  for (long v = upper; v < x.rows(); ++v) x(v, 2) = 0.0004;  // comes within 0.4 mm
  SelfCollision sc(t, x0, fixed);
  SelfCollisionOptions o;
  o.thickness = 0.001;
  o.proximity_iterations = 4;
  const SelfCollisionReport r = sc.resolve(x0, x, o);
  EXPECT_GT(r.pushed, 0);
  for (long v = 0; v < upper; ++v) ASSERT_EQ(x.row(v), x0.row(v)) << "pinned vertex " << v << " moved";
  // Pushed back out towards the thickness (the push is a Jacobi projection, not necessarily all
  // the way), and never through.
  for (long v = upper; v < x.rows(); ++v) ASSERT_GT(x(v, 2), 0.0004) << "vertex " << v;
  EXPECT_EQ(mesh::find_self_intersections(x, t).count(), 0u);
}

TEST(SelfCollision, AFreeMotionIsLeftExactlyAsItIs) {
  Positions x0(0, 3);
  Triangles t(0, 3);
  add_sheet(x0, t, 10, 0.1, 0.0);
  add_sheet(x0, t, 10, 0.1, 0.05);
  Positions x = x0;
  for (long v = 0; v < x.rows(); ++v) x(v, 0) += 0.002 * std::sin(double(v));  // in-plane jiggle
  const Positions moved = x;
  SelfCollision sc(t, x0, std::vector<char>(size_t(x0.rows()), 0));
  const SelfCollisionReport r = sc.resolve(x0, x, SelfCollisionOptions{});
  EXPECT_EQ(r.pushed, 0);
  EXPECT_EQ(r.impacts, 0);
  EXPECT_TRUE(sc.changed().empty());
  EXPECT_EQ(x, moved);
}

// Two sheets that close from 5 mm to 0.5 mm in one step (inside the 1 mm thickness, so the broad
// phase pairs them; the proximity push is left out here): they never come within the
// separation, so continuous detection keeps the motion whole. (The additive detection alone
// stops a pair once nine tenths of its gap has closed, and would have cut this step short.)
TEST(SelfCollision, AnApproachThatStaysApartIsNotCutShort) {
  Positions x0(0, 3);
  Triangles t(0, 3);
  add_sheet(x0, t, 8, 0.05, 0.0);
  const long upper = x0.rows();
  add_sheet(x0, t, 8, 0.04, 0.005);
  Positions x = x0;
  for (long v = upper; v < x.rows(); ++v) x(v, 2) = 0.0005;
  const Positions moved = x;
  SelfCollision sc(t, x0, std::vector<char>(size_t(x0.rows()), 0));
  SelfCollisionOptions o;
  o.proximity_iterations = 0;
  const SelfCollisionReport r = sc.resolve(x0, x, o);
  EXPECT_GT(r.pairs, 0);  // the sheets' swept boxes meet: the pairs were tested
  EXPECT_EQ(r.impacts, 0);
  EXPECT_EQ(x, moved);
  // The same sheets closing to 5 um, under the 10 um separation, are stopped short, still apart.
  for (long v = upper; v < x.rows(); ++v) x(v, 2) = 0.000005;
  const SelfCollisionReport close = sc.resolve(x0, x, o);
  EXPECT_GT(close.impacts, 0);
  for (long v = upper; v < x.rows(); ++v) ASSERT_GT(x(v, 2), o.separation) << "vertex " << v;
  EXPECT_EQ(mesh::find_self_intersections(x, t).count(), 0u);
}

// A strip folded over itself like a crease: one connected mesh, so the normal cones must not
// skip the two halves that face each other.
TEST(SelfCollision, AFoldedStripDoesNotPassThroughItself) {
  const int n = 24, w = 4;
  Positions x0((n + 1) * (w + 1), 3);
  Triangles t(2 * n * w, 3);
  // Rest: a U-shaped fold, the two arms 6 mm apart, joined by a half circle.
  const double arm = 0.05, gap = 0.006;
  for (int i = 0; i <= n; ++i) {
    const double s = double(i) / n;  // along the strip
    Vec3 p;
    if (s < 0.4) p = Vec3(arm * (1 - s / 0.4), 0, 0);
    else if (s > 0.6) p = Vec3(arm * (s - 0.6) / 0.4, 0, gap);
    else {
      const double a = M_PI * (s - 0.4) / 0.2;
      p = Vec3(-0.5 * gap * std::sin(a), 0, 0.5 * gap * (1 - std::cos(a)));
    }
    for (int j = 0; j <= w; ++j) x0.row(i * (w + 1) + j) = p + Vec3(0, 0.01 * j, 0);
  }
  long k = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < w; ++j) {
      const int a = i * (w + 1) + j, b = a + 1, c = a + w + 1, d = c + 1;
      t.row(k++) = Eigen::RowVector3i(a, c, d);
      t.row(k++) = Eigen::RowVector3i(a, d, b);
    }
  ASSERT_EQ(mesh::find_self_intersections(x0, t).count(), 0u);
  // Squeeze the upper arm down through the lower one.
  Positions x = x0;
  for (long v = 0; v < x.rows(); ++v)
    if (x0(v, 2) > 0.9 * gap && x0(v, 0) > 0.01) x(v, 2) -= 2 * gap;
  ASSERT_GT(mesh::find_self_intersections(x, t).count(), 0u);
  SelfCollision sc(t, x0, std::vector<char>(size_t(x0.rows()), 0));
  sc.resolve(x0, x, SelfCollisionOptions{});
  EXPECT_EQ(mesh::find_self_intersections(x, t).count(), 0u);
}

}  // namespace
}  // namespace leman::model
