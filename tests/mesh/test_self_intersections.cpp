#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "core/error.h"
#include "mesh/self_intersections.h"
#include "tests/mesh/shapes.h"

using namespace leman;
using namespace leman::mesh;

namespace {

TriMesh soup(std::initializer_list<Vec3> points, std::initializer_list<std::array<int, 3>> tris) {
  TriMesh m;
  m.vertices.resize(long(points.size()), 3);
  long i = 0;
  for (const Vec3& p : points) m.vertices.row(i++) = p.transpose();
  m.triangles.resize(long(tris.size()), 3);
  i = 0;
  for (const auto& t : tris) m.triangles.row(i++) << t[0], t[1], t[2];
  return m;
}

bool share_vertex(const Triangles& f, long a, long b) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (f(a, i) == f(b, j)) return true;
  return false;
}

std::vector<TrianglePair> unshared_pairs(const Triangles& f) {
  std::vector<TrianglePair> all;
  for (int a = 0; a < int(f.rows()); ++a)
    for (int b = a + 1; b < int(f.rows()); ++b)
      if (!share_vertex(f, a, b)) all.emplace_back(a, b);
  return all;
}

// Separating-axis test in doubles (Eberly; the two normals, the nine edge-edge cross products and
// the six in-plane edge normals): an independent check for generic random triangles, where no
// pair comes within rounding of touching.
bool separated_on(const Vec3& axis, const Vec3 (&a)[3], const Vec3 (&b)[3]) {
  if (axis.squaredNorm() < 1e-30) return false;
  double lo_a = 1e300, hi_a = -1e300, lo_b = 1e300, hi_b = -1e300;
  for (int k = 0; k < 3; ++k) {
    lo_a = std::min(lo_a, axis.dot(a[k]));
    hi_a = std::max(hi_a, axis.dot(a[k]));
    lo_b = std::min(lo_b, axis.dot(b[k]));
    hi_b = std::max(hi_b, axis.dot(b[k]));
  }
  return hi_a < lo_b || hi_b < lo_a;
}

bool sat_intersect(const Vec3 (&a)[3], const Vec3 (&b)[3]) {
  const Vec3 na = (a[1] - a[0]).cross(a[2] - a[0]), nb = (b[1] - b[0]).cross(b[2] - b[0]);
  if (separated_on(na, a, b) || separated_on(nb, a, b)) return false;
  for (int i = 0; i < 3; ++i) {
    const Vec3 ea = a[(i + 1) % 3] - a[i];
    if (separated_on(na.cross(ea), a, b)) return false;
    for (int j = 0; j < 3; ++j) {
      const Vec3 eb = b[(j + 1) % 3] - b[j];
      if (separated_on(ea.cross(eb), a, b) || separated_on(nb.cross(eb), a, b)) return false;
    }
  }
  return true;
}

}  // namespace

TEST(SelfIntersections, CrossingTrianglesAreOnePair) {
  // A horizontal triangle and a vertical one through its middle.
  const TriMesh m =
      soup({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.2, 0.2, -1}, {0.3, 0.2, 1}, {0.25, 0.3, 1}},
           {{0, 1, 2}, {3, 4, 5}});
  const SelfIntersections si = find_self_intersections(m.vertices, m.triangles);
  ASSERT_EQ(si.count(), 1u);
  EXPECT_EQ(si.pairs[0], TrianglePair(0, 1));
  EXPECT_TRUE(si.degenerate.empty());
  // Moved clear of the first, the second triangle no longer meets it.
  TriMesh apart = m;
  apart.vertices.col(0).tail(3).array() += 2.0;
  EXPECT_EQ(find_self_intersections(apart.vertices, apart.triangles).count(), 0u);
}

TEST(SelfIntersections, SharedVerticesAreLeftOutDuplicatesTouch) {
  // Two triangles of a fan meeting at vertex 0 only, one of them folded across the other's plane.
  const TriMesh fan =
      soup({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0.5}, {0, -1, -0.5}}, {{0, 1, 2}, {0, 3, 4}});
  EXPECT_EQ(find_self_intersections(fan.vertices, fan.triangles).count(), 0u);
  // The same, with vertex 0 duplicated: the triangles now touch without sharing an index.
  TriMesh split = fan;
  split.vertices.conservativeResize(6, 3);
  split.vertices.row(5) = split.vertices.row(0);
  split.triangles(1, 0) = 5;
  const SelfIntersections si = find_self_intersections(split.vertices, split.triangles);
  ASSERT_EQ(si.count(), 1u);
  EXPECT_EQ(si.pairs[0], TrianglePair(0, 1));
}

TEST(SelfIntersections, ClosedSphereHasNone) {
  const TriMesh s = shapes::sphere(4);
  const SelfIntersections si = find_self_intersections(s.vertices, s.triangles);
  EXPECT_EQ(si.count(), 0u);
  EXPECT_TRUE(si.degenerate.empty());
}

TEST(SelfIntersections, CubeCornerPushedThroughTheBottomGivesTheExpectedPairs) {
  // Corner 7 = (1, 1, 1) moved to (0.25, 0.25, -0.5), below the bottom face. Its three triangles
  // (3: 5-7-6, 7: 3-6-7, 11: 3-7-5) now cross the bottom face z = 0 where x + y < 1, which is
  // triangle 0 (0-2-1); they meet triangle 1 (1-2-3, x + y > 1) only through vertex 3, and the
  // side faces only at vertices they share.
  TriMesh c = shapes::cube();
  c.vertices.row(7) << 0.25, 0.25, -0.5;
  const SelfIntersections si = find_self_intersections(c.vertices, c.triangles);
  const std::vector<TrianglePair> expected = {{0, 3}, {0, 7}, {0, 11}};
  EXPECT_EQ(si.pairs, expected);
  EXPECT_EQ(confirm_intersections(c.vertices, c.triangles, unshared_pairs(c.triangles)), expected);
  EXPECT_EQ(find_self_intersections(shapes::cube().vertices, c.triangles).count(), 0u);
}

TEST(SelfIntersections, SphereVertexPushedThroughAgreesWithBruteForce) {
  TriMesh s = shapes::sphere(3);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.01, 0.01);
  for (long i = 0; i < s.vertices.rows(); ++i)
    for (int k = 0; k < 3; ++k) s.vertices(i, k) += jitter(rng);
  ASSERT_EQ(find_self_intersections(s.vertices, s.triangles).count(), 0u);
  s.vertices.row(4) << 0.0, 0.0, -1.4;  // the north pole pushed out through the south pole
  const SelfIntersections si = find_self_intersections(s.vertices, s.triangles);
  EXPECT_GT(si.count(), 0u);
  // Every pair found involves a triangle of the pushed vertex's fan.
  for (const auto& [a, b] : si.pairs) {
    const bool a_moved = (s.triangles.row(a).array() == 4).any();
    const bool b_moved = (s.triangles.row(b).array() == 4).any();
    EXPECT_TRUE(a_moved || b_moved) << a << " " << b;
  }
  // Exhaustive: every pair of triangles that share no vertex, tested exactly.
  EXPECT_EQ(si.pairs, confirm_intersections(s.vertices, s.triangles, unshared_pairs(s.triangles)));
}

TEST(SelfIntersections, ThreadsDoNotChangeTheResult) {
  // Two overlapping spheres of 8192 triangles each: they cross along a circle.
  TriMesh b = shapes::sphere(5);
  b.vertices.col(0).array() += 0.7;
  b.vertices.col(2).array() += 0.1;
  const TriMesh both = shapes::merged(shapes::sphere(5), b);
  SelfIntersectionOptions one;
  one.threads = 1;
  const SelfIntersections reference = find_self_intersections(both.vertices, both.triangles, one);
  EXPECT_GT(reference.count(), 200u);
  for (const auto& [a, c] : reference.pairs) EXPECT_TRUE(a < 8192 && c >= 8192) << a << " " << c;
  for (int threads : {0, 2, 3, 7}) {
    SelfIntersectionOptions o;
    o.threads = threads;
    EXPECT_EQ(find_self_intersections(both.vertices, both.triangles, o).pairs, reference.pairs)
        << threads;
  }
  SelfIntersectionOptions bad;
  bad.threads = -1;
  EXPECT_THROW(find_self_intersections(both.vertices, both.triangles, bad), Error);
}

TEST(SelfIntersections, CoplanarOverlapIsFoundCoplanarNeighboursAreNot) {
  // Two triangles in z = 0 overlapping in an area, and a third beside them in the same plane.
  const TriMesh m = soup({{0, 0, 0},
                          {2, 0, 0},
                          {0, 2, 0},
                          {0.5, 0.5, 0},
                          {3, 0.5, 0},
                          {0.5, 3, 0},
                          {5, 5, 0},
                          {6, 5, 0},
                          {5, 6, 0}},
                         {{0, 1, 2}, {3, 4, 5}, {6, 7, 8}});
  const SelfIntersections si = find_self_intersections(m.vertices, m.triangles);
  ASSERT_EQ(si.count(), 1u);
  EXPECT_EQ(si.pairs[0], TrianglePair(0, 1));
  // Coplanar and touching at one point (corner on an edge) counts too: contact is exact.
  const TriMesh touch = soup({{0, 0, 0}, {2, 0, 0}, {0, 2, 0}, {1, 1, 0}, {2, 2, 0}, {1, 3, 0}},
                             {{0, 1, 2}, {3, 4, 5}});
  EXPECT_EQ(find_self_intersections(touch.vertices, touch.triangles).count(), 1u);
}

TEST(SelfIntersections, DegenerateTrianglesAreReportedAndTested) {
  // 1: collinear corners (a segment) piercing triangle 0; 2: all corners at one point lying on
  // triangle 0; 3: a repeated index, a segment far away; 4: a segment that misses.
  const TriMesh m = soup({{0, 0, 0},
                          {1, 0, 0},
                          {0, 1, 0},  // 0-2
                          {0.2, 0.2, -1},
                          {0.2, 0.2, 1},
                          {0.2, 0.2, 0.5},  // 3-5
                          {0.3, 0.3, 0},
                          {0.3, 0.3, 0},
                          {0.3, 0.3, 0},  // 6-8
                          {5, 5, 5},
                          {6, 6, 6},  // 9-10
                          {2, 2, -1},
                          {2, 2, 1},
                          {2, 2, 0.25}},  // 11-13
                         {{0, 1, 2}, {3, 4, 5}, {6, 7, 8}, {9, 9, 10}, {11, 12, 13}});
  SelfIntersections si;
  ASSERT_NO_THROW(si = find_self_intersections(m.vertices, m.triangles));
  EXPECT_EQ(si.degenerate, (std::vector<int>{1, 2, 3, 4}));
  EXPECT_EQ(si.pairs, (std::vector<TrianglePair>{{0, 1}, {0, 2}}));
  // A zero-area triangle with a vertex shared with its neighbour is not trusted.
  const TriMesh sliver = soup({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 0, 0}}, {{0, 1, 2}, {0, 1, 3}});
  EXPECT_EQ(confirm_intersections(sliver.vertices, sliver.triangles, {{0, 1}}).size(), 1u);
  EXPECT_EQ(find_self_intersections(sliver.vertices, sliver.triangles).count(), 0u);
}

TEST(SelfIntersections, RandomSoupsAgreeWithAnIndependentTest) {
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> unit(0.0, 1.0), offset(-0.12, 0.12);
  for (int trial = 0; trial < 2; ++trial) {
    // Trial 0: small separate triangles. Trial 1: large triangles on a shared pool of vertices,
    // so many pairs share vertices (left out) and the rest cross often.
    TriMesh m;
    const int n = trial == 0 ? 400 : 150;
    if (trial == 0) {
      m.vertices.resize(3 * n, 3);
      m.triangles.resize(n, 3);
      for (int t = 0; t < n; ++t) {
        const Vec3 c(unit(rng), unit(rng), unit(rng));
        for (int k = 0; k < 3; ++k)
          m.vertices.row(3 * t + k) = (c + Vec3(offset(rng), offset(rng), offset(rng))).transpose();
        m.triangles.row(t) << 3 * t, 3 * t + 1, 3 * t + 2;
      }
    } else {
      m.vertices.resize(200, 3);
      for (long i = 0; i < 200; ++i) m.vertices.row(i) << unit(rng), unit(rng), unit(rng);
      m.triangles.resize(n, 3);
      std::uniform_int_distribution<int> pick(0, 199);
      for (int t = 0; t < n; ++t) {
        int a = pick(rng), b = pick(rng), c = pick(rng);
        while (b == a) b = pick(rng);
        while (c == a || c == b) c = pick(rng);
        m.triangles.row(t) << a, b, c;
      }
    }
    std::vector<TrianglePair> brute;
    for (const auto& [a, b] : unshared_pairs(m.triangles)) {
      Vec3 ta[3], tb[3];
      for (int k = 0; k < 3; ++k) {
        ta[k] = m.vertices.row(m.triangles(a, k));
        tb[k] = m.vertices.row(m.triangles(b, k));
      }
      if (sat_intersect(ta, tb)) brute.emplace_back(a, b);
    }
    const SelfIntersections si = find_self_intersections(m.vertices, m.triangles);
    EXPECT_GT(brute.size(), size_t(trial == 0 ? 20 : 500));  // the test has something to find
    EXPECT_EQ(si.pairs, brute) << "trial " << trial;
  }
}

TEST(SelfIntersections, ConfirmFollowsCgalsRuleForSharedCorners) {
  // Triangle 0 in z = 0; 1 shares its edge 0-1 folded flat onto it; 2 shares the edge, opened flat
  // to the other side; 3 shares the edge at a right angle; 4 shares vertex 0 and dips through 0's
  // interior; 5 shares vertex 0 and stays above; 6 shares nothing and crosses.
  const TriMesh m =
      soup({{0, 0, 0},
            {1, 0, 0},
            {0, 1, 0},
            {0.6, 0.6, 0},
            {0.5, -1, 0},
            {0.5, 0, 1},
            {0.4, 0.1, -0.5},
            {0.1, 0.4, 0.5},
            {-1, -1, 1},
            {-1, 0, 1},
            {0.2, 0.2, -1},
            {0.3, 0.2, 1},
            {0.25, 0.3, 1}},
           {{0, 1, 2}, {1, 0, 3}, {1, 0, 4}, {1, 0, 5}, {0, 6, 7}, {0, 8, 9}, {10, 11, 12}});
  const std::vector<TrianglePair> candidates = {{0, 1}, {0, 2}, {0, 3}, {0, 4},
                                                {0, 5}, {0, 6}, {4, 0}};
  const std::vector<TrianglePair> expected = {{0, 1}, {0, 4}, {0, 6}, {4, 0}};
  EXPECT_EQ(confirm_intersections(m.vertices, m.triangles, candidates), expected);
  EXPECT_TRUE(confirm_intersections(m.vertices, m.triangles, {}).empty());
  // The same triangle twice over (three shared corners) always counts.
  const TriMesh twice = soup({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}, {2, 1, 0}});
  EXPECT_EQ(confirm_intersections(twice.vertices, twice.triangles, {{0, 1}}).size(), 1u);
}

TEST(SelfIntersections, RefusesBadInputBeforeAnyGeometry) {
  TriMesh m = shapes::cube();
  TriMesh bad_index = m;
  bad_index.triangles(5, 1) = 8;
  EXPECT_THROW(find_self_intersections(bad_index.vertices, bad_index.triangles), Error);
  EXPECT_THROW(confirm_intersections(bad_index.vertices, bad_index.triangles, {{5, 0}}), Error);
  TriMesh nan = m;
  nan.vertices(3, 2) = std::numeric_limits<double>::quiet_NaN();
  try {
    find_self_intersections(nan.vertices, nan.triangles);
    ADD_FAILURE() << "a NaN coordinate was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("vertex 3"), std::string::npos) << e.what();
  }
  nan.vertices(3, 2) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(find_self_intersections(nan.vertices, nan.triangles), Error);
  EXPECT_THROW(confirm_intersections(nan.vertices, nan.triangles, {{1, 7}}), Error);  // both use 3
  EXPECT_NO_THROW(confirm_intersections(nan.vertices, nan.triangles, {{2, 4}}));  // neither does
  EXPECT_THROW(confirm_intersections(m.vertices, m.triangles, {{2, 2}}), Error);
  EXPECT_THROW(confirm_intersections(m.vertices, m.triangles, {{0, 12}}), Error);
  EXPECT_EQ(find_self_intersections(Positions(0, 3), Triangles(0, 3)).count(), 0u);
}
