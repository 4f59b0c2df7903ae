#include "implicit/level_set.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "implicit/superquadric.h"
#include "implicit/union_query.h"

using namespace leman;
using namespace leman::implicit;

namespace {

LevelSet superquadric_set(const Superquadric& s, double dx, double band) {
  Box3 b;
  b.extend(-s.axes);
  b.extend(s.axes);
  return LevelSet::from_field([s](const Vec3& p) { return radial_distance(s, p); }, b,
                              {dx, band});
}

LevelSet sphere_set(double r, double dx) {
  return superquadric_set({Vec3(r, r, r), 1, 1}, dx, 4 * dx);
}

// Distance to a superquadric surface by brute force over a dense parametric sampling.
double brute_distance(const Superquadric& s, const Vec3& p) {
  double best = 1e300;
  const int n = 400;
  for (int i = 0; i <= n; ++i) {
    const double eta = -M_PI / 2 + M_PI * i / n;
    for (int j = 0; j < 2 * n; ++j) {
      const double om = -M_PI + M_PI * j / n;
      best = std::min(best, (surface_point(s, eta, om) - p).squaredNorm());
    }
  }
  const double d = std::sqrt(best);
  return inside_outside(s, p) < 1 ? -d : d;
}

}  // namespace

TEST(LevelSet, SphereDistanceWithinOneVoxel) {
  const double r = 0.05, dx = 0.004;
  const LevelSet ls = sphere_set(r, dx);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  double worst = 0;
  for (int i = 0; i < 500; ++i) {
    Vec3 dir(u(rng), u(rng), u(rng));
    dir.normalize();
    const double rad = r + (u(rng) * 0.5 + 0.5) * 4 * dx - 3 * dx;  // band and inside
    const Vec3 p = dir * std::max(rad, 0.0);
    worst = std::max(worst, std::abs(ls.value(p) - (p.norm() - r)));
  }
  EXPECT_LT(worst, dx);
  EXPECT_LT(worst, 0.25 * dx) << "rebuilt SDF should be well inside one voxel";
}

TEST(LevelSet, InteriorIsFilledWithTrueDistance) {
  const double r = 0.05, dx = 0.004;
  const LevelSet ls = sphere_set(r, dx);
  EXPECT_NEAR(ls.value(Vec3::Zero()), -r, dx);
  EXPECT_NEAR(ls.value(Vec3(0.02, 0, 0)), -0.03, dx);
}

TEST(LevelSet, SuperquadricDistanceWithinOneVoxelOfAnalytic) {
  const Superquadric s{Vec3(0.05, 0.03, 0.08), 0.6, 1.4};
  const double dx = 0.003;
  const LevelSet ls = superquadric_set(s, dx, 4 * dx);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  int tested = 0;
  double worst = 0;
  while (tested < 60) {
    const Vec3 p(u(rng) * 0.065, u(rng) * 0.045, u(rng) * 0.095);
    const double exact = brute_distance(s, p);
    if (exact > 3 * dx || exact < -0.01) continue;  // band (and just inside)
    worst = std::max(worst, std::abs(ls.value(p) - exact));
    ++tested;
  }
  EXPECT_LT(worst, dx);
}

TEST(LevelSet, GradientMatchesFiniteDifferences) {
  const Superquadric s{Vec3(0.05, 0.03, 0.08), 0.8, 1.2};
  const double dx = 0.003;
  const LevelSet ls = superquadric_set(s, dx, 4 * dx);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  Positions pts(200, 3);
  for (long i = 0; i < pts.rows(); ++i) {
    // Keep points away from cell faces so the central difference stays inside one cell, where
    // the trilinear interpolant is smooth.
    Vec3 p(u(rng) * 0.06, u(rng) * 0.04, u(rng) * 0.09);
    for (int k = 0; k < 3; ++k) p[k] = (std::floor(p[k] / dx) + 0.2 + 0.6 * (u(rng) * 0.5 + 0.5)) * dx;
    pts.row(i) = p.transpose();
  }
  VecX d;
  Positions g;
  ls.query(pts, d, g);
  const double h = 1e-3 * dx;
  for (long i = 0; i < pts.rows(); ++i) {
    const Vec3 p = pts.row(i);
    EXPECT_EQ(d[i], ls.value(p));
    for (int k = 0; k < 3; ++k) {
      Vec3 e = Vec3::Zero();
      e[k] = h;
      const double fd = (ls.value(p + e) - ls.value(p - e)) / (2 * h);
      EXPECT_NEAR(g(i, k), fd, 2e-3 * std::max(1.0, std::abs(fd))) << "point " << i << " axis " << k;
    }
  }
}

TEST(LevelSet, SphereGradientIsTheOutwardNormal) {
  const double r = 0.05, dx = 0.003;
  const LevelSet ls = sphere_set(r, dx);
  Positions pts(3, 3);
  pts << 0.051, 0.004, -0.003, -0.01, 0.048, 0.012, 0.02, -0.02, -0.04;
  VecX d;
  Positions g;
  ls.query(pts, d, g);
  for (long i = 0; i < 3; ++i) {
    const Vec3 n = Vec3(pts.row(i)).normalized();
    EXPECT_GT(Vec3(g.row(i)).normalized().dot(n), 0.995);
    EXPECT_NEAR(Vec3(g.row(i)).norm(), 1.0, 0.05);
  }
}

TEST(LevelSet, VolumeMatchesAnalytic) {
  const Superquadric s{Vec3(0.04, 0.03, 0.09), 0.7, 1.0};
  const LevelSet ls = superquadric_set(s, 0.003, 0.012);
  EXPECT_NEAR(ls.volume() / volume(s), 1.0, 0.02);
}

TEST(LevelSet, PolygoniseGivesSurfacePoints) {
  const double r = 0.05, dx = 0.004;
  const LevelSet ls = sphere_set(r, dx);
  Positions v;
  Triangles f;
  ls.polygonise(v, f);
  ASSERT_GT(f.rows(), 100);
  for (long i = 0; i < v.rows(); ++i) EXPECT_NEAR(v.row(i).norm(), r, 0.25 * dx);
  // Outward orientation: positive signed volume.
  double vol = 0;
  for (long t = 0; t < f.rows(); ++t)
    vol += Vec3(v.row(f(t, 0))).dot(Vec3(v.row(f(t, 1))).cross(Vec3(v.row(f(t, 2))))) / 6;
  EXPECT_NEAR(vol, 4.0 / 3.0 * M_PI * r * r * r, 0.03 * vol);
}

TEST(LevelSet, RejectsBadOptions) {
  EXPECT_THROW(sphere_set(0.05, 0.0), Error);
  EXPECT_THROW(sphere_set(0.05, -1.0), Error);
}

TEST(UnionQuery, IsTheMinimumAndNamesTheMuscle) {
  const double r = 0.03, dx = 0.003;
  const LevelSet a = sphere_set(r, dx);
  Iso3 ta = Iso3::Identity(), tb = Iso3::Identity();
  ta.translation() = Vec3(-0.03, 0, 0);
  tb.translation() = Vec3(0.03, 0, 0);  // the two spheres touch at the origin
  const UnionQuery u({{a, ta}, {a, tb}});
  const UnionSample left = u.query(Vec3(-0.05, 0.0, 0.0));
  EXPECT_EQ(left.which, 0);
  EXPECT_NEAR(left.distance, -0.01, dx);
  const UnionSample right = u.query(Vec3(0.065, 0.0, 0.0));
  EXPECT_EQ(right.which, 1);
  EXPECT_NEAR(right.distance, 0.005, 0.3 * dx);
  EXPECT_GT(right.gradient.x(), 0.95);
}

TEST(UnionQuery, SignIsRightBetweenTouchingMuscles) {
  const double r = 0.03, dx = 0.003;
  const LevelSet a = sphere_set(r, dx);
  Iso3 ta = Iso3::Identity(), tb = Iso3::Identity();
  ta.translation() = Vec3(-0.0315, 0, 0);
  tb.translation() = Vec3(0.0315, 0, 0);  // a 3 mm gap between them
  const UnionQuery u({{a, ta}, {a, tb}});
  // In the gap, off the axis: outside both.
  for (double y = 0.0; y <= 0.02; y += 0.005) {
    const Vec3 p(0, y, 0);
    const double exact = std::min((p - ta.translation()).norm(), (p - tb.translation()).norm()) - r;
    EXPECT_GT(u.query(p).distance, 0.0) << "y = " << y;
    EXPECT_NEAR(u.query(p).distance, exact, 0.3 * dx);
  }
  // Just inside either sphere near the gap: negative.
  EXPECT_LT(u.query(Vec3(-0.004, 0, 0)).distance, 0.0);
  EXPECT_LT(u.query(Vec3(0.004, 0, 0)).distance, 0.0);
}

// The interpolant reads each stencil from one block of 8^3 values padded with its neighbours'
// first layer. A wrong padding value shows as a jump where a walk crosses a block face; a true
// distance changes by at most the step (slightly more between samples of a rebuilt one).
TEST(LevelSet, InterpolantIsContinuousAcrossBlocks) {
  const double dx = 0.003;
  const LevelSet ls = superquadric_set({Vec3(0.03, 0.02, 0.05), 0.6, 1.4}, dx, 0.012);
  const Box3 b = ls.bounds();
  std::mt19937 rng(11);
  const double h = 0.05 * dx;
  double steepest = 0;
  long steps = 0, crossings = 0;
  for (int axis = 0; axis < 3; ++axis)
    for (int line = 0; line < 40; ++line) {
      Vec3 p;
      for (int a = 0; a < 3; ++a)
        p[a] = std::uniform_real_distribution<double>(b.min[a], b.max[a])(rng);
      p[axis] = b.min[axis] - 2 * dx;
      double prev = ls.value(p);
      while (p[axis] < b.max[axis] + 2 * dx) {
        const double before = p[axis];
        p[axis] += h;
        const double d = ls.value(p);
        steepest = std::max(steepest, std::abs(d - prev) / h);
        crossings += std::floor(p[axis] / (8 * dx)) != std::floor(before / (8 * dx));
        prev = d;
        ++steps;
      }
    }
  EXPECT_GT(crossings, 300) << "the walks must cross many block faces";
  EXPECT_GT(steps, 50000);
  EXPECT_LT(steepest, 1.5) << "a jump in the interpolant (largest slope " << steepest << ")";
}

// The union skips a muscle whose stored lower bound is not below the best distance found so
// far: it must still give the minimum over all of them, everywhere (each member sampled alone
// here, in its own frame, with no bound at all).
TEST(UnionQuery, EqualsTheMinimumOverEveryMember) {
  const LevelSet a = superquadric_set({Vec3(0.03, 0.02, 0.06), 0.7, 1.2}, 0.003, 0.012);
  const LevelSet b = sphere_set(0.025, 0.003);
  std::vector<Placed> placed;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int m = 0; m < 6; ++m) {
    Iso3 t = Iso3::Identity();
    t.linear() = Eigen::AngleAxisd(3 * u(rng), Vec3(u(rng), u(rng), u(rng)).normalized()).toRotationMatrix();
    t.translation() = 0.03 * Vec3(u(rng), u(rng), u(rng));
    placed.push_back({m % 2 ? b : a, t});
  }
  const UnionQuery q(placed);
  Positions pts(20000, 3);
  for (long i = 0; i < pts.rows(); ++i) pts.row(i) = 0.09 * Vec3(u(rng), u(rng), u(rng)).transpose();
  VecX dist;
  Positions grad;
  VecXi which;
  q.query(pts, dist, grad, which);
  long inside_two = 0, worst = -1;
  double err = 0;
  for (long i = 0; i < pts.rows(); ++i) {
    double best = q.far_distance();
    int best_m = -1, below = 0;
    for (size_t m = 0; m < placed.size(); ++m) {
      const double d = placed[m].level_set.value(placed[m].world_from_local.inverse() * Vec3(pts.row(i)));
      below += d < 0;
      if (d < best) {
        best = d;
        best_m = int(m);
      }
    }
    inside_two += below >= 2;
    if (std::abs(dist[i] - best) > err) {
      err = std::abs(dist[i] - best);
      worst = i;
    }
    if (best < q.far_distance() - 1e-9) {
      ASSERT_EQ(which[i], best_m) << "point " << i << ": " << dist[i] << " vs " << best;
    }
  }
  // The kernels map points into index space in single precision: 1e-7 m is 3e-5 voxels here.
  EXPECT_LT(err, 1e-7) << "point " << worst;
  EXPECT_GT(inside_two, 100) << "the members must overlap";
}

TEST(UnionQuery, BatchEqualsSingleBitForBit) {
  const LevelSet a = superquadric_set({Vec3(0.03, 0.02, 0.06), 0.7, 1.2}, 0.003, 0.012);
  Iso3 ta = Iso3::Identity(), tb = Iso3::Identity();
  tb.linear() = Eigen::AngleAxisd(0.7, Vec3(0.3, 1, 0.2).normalized()).toRotationMatrix();
  tb.translation() = Vec3(0.02, 0.01, 0.03);
  const UnionQuery u({{a, ta}, {a, tb}});
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> d(-0.09, 0.09);
  Positions pts(20000, 3);
  for (long i = 0; i < pts.rows(); ++i) pts.row(i) << d(rng), d(rng), d(rng);
  VecX dist;
  Positions grad;
  VecXi which;
  u.query(pts, dist, grad, which);
  int near_surface = 0;
  for (long i = 0; i < pts.rows(); ++i) {
    const UnionSample s = u.query(Vec3(pts.row(i)));
    ASSERT_EQ(s.distance, dist[i]);
    ASSERT_EQ(s.which, which[i]);
    ASSERT_EQ(s.gradient.x(), grad(i, 0));
    ASSERT_EQ(s.gradient.y(), grad(i, 1));
    ASSERT_EQ(s.gradient.z(), grad(i, 2));
    near_surface += std::abs(dist[i]) < 0.01;
  }
  EXPECT_GT(near_surface, 100);
}

// The eight-wide kernel must give what the one-point kernel gives, bit for bit: rotated and
// stretched members, an exact duplicate (a tie, won by the lower index), a point count that
// leaves short groups, and more members than one mask of 64 and than the pending slots hold.
TEST(UnionQuery, WideKernelEqualsOneAtATime) {
  const LevelSet a = superquadric_set({Vec3(0.03, 0.02, 0.06), 0.7, 1.2}, 0.003, 0.012);
  const LevelSet b = sphere_set(0.025, 0.003);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1, 1);
  auto rotation = [&] {
    return Eigen::AngleAxisd(3 * u(rng), Vec3(u(rng), u(rng), u(rng)).normalized()).toRotationMatrix();
  };
  auto compare = [&](const std::vector<Placed>& placed, double spread, long count, int* winners,
                     long nan_every = 0) {
    UnionQuery q(placed);
    if (!q.wide()) return false;
    Positions pts(count, 3);
    for (long i = 0; i < count; ++i) pts.row(i) = spread * Vec3(u(rng), u(rng), u(rng)).transpose();
    // NaN coordinates among ordinary points: no muscle holds them, and they must not keep the
    // other points of their group from their muscles.
    for (long i = 0; nan_every > 0 && i < count; i += nan_every) pts(i, i % 3) = std::nan("");
    VecX d1, dw;
    Positions g1, gw;
    VecXi w1, ww;
    q.query(pts, dw, gw, ww);
    q.set_wide(false);
    EXPECT_FALSE(q.wide());
    q.query(pts, d1, g1, w1);
    long differ = 0, first = -1;
    for (long i = 0; i < count; ++i) {
      const bool same = dw[i] == d1[i] && ww[i] == w1[i] && gw(i, 0) == g1(i, 0) &&
                        gw(i, 1) == g1(i, 1) && gw(i, 2) == g1(i, 2);
      if (!same && first < 0) first = i;
      differ += !same;
      if (w1[i] >= 0) ++winners[w1[i]];
    }
    EXPECT_EQ(differ, 0) << "first at point " << first << ": " << dw[std::max(first, 0L)] << " vs "
                         << d1[std::max(first, 0L)];
    q.set_wide(true);
    for (long i = 0; i < count; i += 97) {  // single queries take the batch's path
      const UnionSample s = q.query(Vec3(pts.row(i)));
      EXPECT_EQ(s.distance, dw[i]);
      EXPECT_EQ(s.which, ww[i]);
    }
    return true;
  };

  std::vector<Placed> placed;
  for (int m = 0; m < 6; ++m) {
    Aff3 t = Aff3::Identity();
    t.linear() = rotation();
    if (m >= 4) t.linear() = t.linear() * Eigen::Vector3d(1.3, 0.85, 1.0).asDiagonal();  // stretched
    t.translation() = 0.03 * Vec3(u(rng), u(rng), u(rng));
    placed.push_back({m % 2 ? b : a, t});
  }
  placed.push_back(placed[2]);  // member 6 ties member 2 everywhere
  int winners[8] = {0};
  if (!compare(placed, 0.09, 20003, winners)) GTEST_SKIP() << "the processor has no AVX2";
  for (int m = 0; m < 6; ++m) EXPECT_GT(winners[m], 20) << "member " << m << " must win somewhere";
  EXPECT_EQ(winners[6], 0) << "a tie goes to the lower index";
  int nan_winners[8] = {0};
  compare(placed, 0.09, 20003, nan_winners, 5);

  // 70 small overlapping spheres: up to dozens of candidates per point.
  const LevelSet small = sphere_set(0.01, 0.002);
  std::vector<Placed> many;
  for (int m = 0; m < 70; ++m) {
    Aff3 t = Aff3::Identity();
    t.linear() = rotation();
    t.translation() = 0.02 * Vec3(u(rng), u(rng), u(rng));
    many.push_back({small, t});
  }
  int many_winners[70] = {0};
  compare(many, 0.035, 5001, many_winners);
  int won = 0;
  for (int w : many_winners) won += w > 0;

  EXPECT_GT(won, 60);
}

TEST(UnionQuery, FarPointsAreCulled) {
  const LevelSet a = sphere_set(0.03, 0.003);
  const UnionQuery u({{a, Iso3::Identity()}});
  const UnionSample s = u.query(Vec3(1, 1, 1));
  EXPECT_EQ(s.which, -1);
  EXPECT_EQ(s.distance, u.far_distance());
  EXPECT_EQ(s.gradient, Vec3::Zero());
}

TEST(UnionQuery, NearListsEveryCloseMuscle) {
  const LevelSet a = sphere_set(0.03, 0.003);
  Iso3 tb = Iso3::Identity();
  tb.translation() = Vec3(0.04, 0, 0);
  const UnionQuery u({{a, Iso3::Identity()}, {a, tb}});
  std::vector<UnionSample> near;
  u.near(Vec3(0.02, 0, 0), 0.0, near);  // inside both
  ASSERT_EQ(near.size(), 2u);
  EXPECT_NEAR(near[0].distance, -0.01, 0.003);
  EXPECT_NEAR(near[1].distance, -0.01, 0.003);
  u.near(Vec3(-0.02, 0, 0), 0.0, near);
  ASSERT_EQ(near.size(), 1u);
  EXPECT_EQ(near[0].which, 0);
}

TEST(ContourField, SphereFieldGivesSphereMesh) {
  Positions v;
  Triangles f;
  Box3 b;
  b.extend(Vec3(-0.06, -0.06, -0.06));
  b.extend(Vec3(0.06, 0.06, 0.06));
  contour_field(
      [](const Positions& p, VecX& d) {
        d.resize(p.rows());
        for (long i = 0; i < p.rows(); ++i) d[i] = p.row(i).norm() - 0.05;
      },
      b, 0.005, 0.0, v, f);
  ASSERT_GT(v.rows(), 100);
  for (long i = 0; i < v.rows(); ++i) EXPECT_NEAR(v.row(i).norm(), 0.05, 0.001);
}

TEST(UnionQuery, ClosestPointsLieOnTheSurface) {
  const double r = 0.03, dx = 0.002;
  const LevelSet a = sphere_set(r, dx);
  Iso3 t = Iso3::Identity();
  t.translation() = Vec3(0.1, 0, 0);
  const UnionQuery u({{a, Aff3(t)}});
  Positions p(4, 3), c;
  p << 0.1 + 0.035, 0, 0, 0.1, 0.02, 0.01, 0.1 - 0.01, -0.01, 0.02, 5, 5, 5;
  VecXi which;
  u.closest_points(p, c, which);
  for (long i = 0; i < 3; ++i) {
    EXPECT_EQ(which[i], 0);
    EXPECT_NEAR((Vec3(c.row(i)) - Vec3(0.1, 0, 0)).norm(), r, 0.3 * dx) << i;
    // Along the ray from the centre.
    EXPECT_GT((Vec3(c.row(i)) - t.translation()).normalized().dot((Vec3(p.row(i)) - t.translation()).normalized()), 0.999);
  }
  EXPECT_EQ(which[3], -1);
  EXPECT_EQ(Vec3(c.row(3)), Vec3(p.row(3)));
}

TEST(LevelSet, AbsurdGridIsRefusedBeforeAllocating) {
  const Superquadric s{Vec3(5, 5, 5), 1, 1};
  Box3 b;
  b.extend(-s.axes);
  b.extend(s.axes);
  try {
    LevelSet::from_field([s](const Vec3& p) { return radial_distance(s, p); }, b, {0.001, 0.004});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("too large"), std::string::npos) << e.what();
  }
}

// The smooth union of two overlapping spheres: the least distance where the two nearest differ by
// the blend radius or more, below it in the crease, with a gradient that matches the blended
// distance's finite differences and turns smoothly across the crease; the wide kernel gives the
// one-point kernel's result bit for bit.
TEST(UnionQuery, BlendedUnionRoundsTheCrease) {
  // A band wider than any distance sampled plus the blend radius, so the second-nearest sphere's
  // distance is a distance wherever it is within the blend of the nearest.
  const LevelSet s = superquadric_set({Vec3(0.03, 0.03, 0.03), 1, 1}, 0.002, 0.05);
  Aff3 left = Aff3::Identity(), right = Aff3::Identity();
  left.translation() = Vec3(-0.02, 0, 0);
  right.translation() = Vec3(0.02, 0, 0);
  UnionQuery q({{s, left}, {s, right}});
  const double k = 0.01;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.06, 0.06);
  Positions pts(2000, 3);
  for (long i = 0; i < pts.rows(); ++i) pts.row(i) = Vec3(u(rng), u(rng), u(rng)).transpose();
  VecX d0, d, d1;
  Positions g0, g, g1;
  VecXi w0, w, w1;
  q.query(pts, d0, g0, w0);
  q.query(pts, d, g, w, k);
  int blended = 0;
  for (long i = 0; i < pts.rows(); ++i) {
    EXPECT_LE(d[i], d0[i]);
    EXPECT_EQ(w[i], w0[i]);
    const Vec3 p = pts.row(i);
    const double da = q.placed(0).level_set.value(p - left.translation());
    const double db = q.placed(1).level_set.value(p - right.translation());
    if (std::abs(da - db) > k + 1e-4) {
      EXPECT_NEAR(d[i], d0[i], 1e-6);
    }
    blended += d[i] < d0[i] - 1e-6;
  }
  EXPECT_GT(blended, 100);
  // Finite differences of the blended distance across the crease plane x = 0, just outside.
  for (double y : {0.02, 0.025, 0.03}) {
    for (double x : {-0.004, -0.001, 0.0, 0.001, 0.004}) {
      const Vec3 p(x, y, 0.003);
      const UnionSample c = q.query(p, k);
      const double h = 2e-4;
      Vec3 fd;
      for (int a = 0; a < 3; ++a) {
        Vec3 e = Vec3::Zero();
        e[a] = h;
        fd[a] = (q.query(p + e, k).distance - q.query(p - e, k).distance) / (2 * h);
      }
      EXPECT_LT((fd - c.gradient).norm(), 0.05) << "at " << p.transpose();
      EXPECT_GT(c.gradient.y(), 0.5);  // out of the crease, not into either sphere
    }
  }
  if (!q.wide()) return;
  q.set_wide(false);
  q.query(pts, d1, g1, w1, k);
  for (long i = 0; i < pts.rows(); ++i) {
    ASSERT_EQ(d1[i], d[i]) << i;
    ASSERT_EQ(w1[i], w[i]);
    ASSERT_EQ(g1(i, 0), g(i, 0));
    ASSERT_EQ(g1(i, 1), g(i, 1));
    ASSERT_EQ(g1(i, 2), g(i, 2));
  }
}
