#include "mesh/closest.h"

#include <gtest/gtest.h>

#include <random>

#include "core/error.h"

using namespace leman;
using namespace leman::mesh;

namespace {

// A bumpy closed grid surface: a torus sampled coarsely, enough triangles for a real tree.
TriMesh torus(int nu, int nv) {
  TriMesh m;
  m.vertices.resize(nu * nv, 3);
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * M_PI * i / nu, v = 2 * M_PI * j / nv;
      const double r = 0.3 + 0.05 * std::sin(3 * u);
      m.vertices.row(i * nv + j) << (1 + r * std::cos(v)) * std::cos(u), (1 + r * std::cos(v)) * std::sin(u),
          r * std::sin(v);
    }
  m.triangles.resize(2 * nu * nv, 3);
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const int a = i * nv + j, b = ((i + 1) % nu) * nv + j, c = ((i + 1) % nu) * nv + (j + 1) % nv,
                d = i * nv + (j + 1) % nv;
      m.triangles.row(2 * (i * nv + j)) << a, b, c;
      m.triangles.row(2 * (i * nv + j) + 1) << a, c, d;
    }
  return m;
}

}  // namespace

TEST(ClosestPoint, MatchesBruteForceAndItsBarycentricsRebuildThePoint) {
  const TriMesh m = torus(40, 16);
  const ClosestPoint tree(m.vertices, m.triangles);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.6, 1.6);
  for (int q = 0; q < 300; ++q) {
    const Vec3 p(u(rng), u(rng), 0.5 * u(rng));
    double best = 1e300;
    for (long t = 0; t < m.triangles.rows(); ++t) {
      Vec3 b;
      const Vec3 c = closest_on_triangle(p, m.vertices.row(m.triangles(t, 0)), m.vertices.row(m.triangles(t, 1)),
                                         m.vertices.row(m.triangles(t, 2)), b);
      best = std::min(best, (c - p).norm());
    }
    const SurfacePoint sp = tree.closest(p);
    EXPECT_NEAR(sp.distance, best, 1e-12);
    const auto tri = m.triangles.row(sp.triangle);
    const Vec3 rebuilt = sp.bary[0] * Vec3(m.vertices.row(tri[0])) + sp.bary[1] * Vec3(m.vertices.row(tri[1])) +
                         sp.bary[2] * Vec3(m.vertices.row(tri[2]));
    EXPECT_LT((rebuilt - sp.point).norm(), 1e-12);
    EXPECT_NEAR(sp.bary.sum(), 1.0, 1e-12);
    EXPECT_GE(sp.bary.minCoeff(), -1e-12);
  }
}

TEST(ClosestPoint, PointsOnTheSurfaceAreAtDistanceZero) {
  const TriMesh m = torus(20, 10);
  const ClosestPoint tree(m.vertices, m.triangles);
  const SurfaceDistance d = distance_to_surface(m.vertices, tree);
  EXPECT_LT(d.max, 1e-12);
  Positions shifted = m.vertices;
  shifted.col(2).array() += 2.0;  // far above: every distance at least the gap
  EXPECT_GT(distance_to_surface(shifted, tree).mean, 1.0);
  EXPECT_THROW(ClosestPoint(Positions(0, 3), Triangles(0, 3)), Error);
}
