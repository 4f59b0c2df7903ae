#include "implicit/superquadric.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace leman;
using namespace leman::implicit;

TEST(Superquadric, SurfacePointsSatisfyInsideOutside) {
  const Superquadric shapes[] = {{Vec3(0.05, 0.03, 0.08), 1.0, 1.0},
                                 {Vec3(0.05, 0.03, 0.08), 0.4, 1.6},
                                 {Vec3(0.02, 0.06, 0.04), 1.8, 0.3}};
  for (const auto& s : shapes)
    for (double eta = -1.5; eta <= 1.5; eta += 0.25)
      for (double om = -3.0; om <= 3.0; om += 0.5)
        EXPECT_NEAR(inside_outside(s, surface_point(s, eta, om)), 1.0, 1e-9);
}

TEST(Superquadric, RadialDistanceIsExactForSphere) {
  const Superquadric s{Vec3(0.1, 0.1, 0.1), 1.0, 1.0};
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  for (int i = 0; i < 100; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    EXPECT_NEAR(radial_distance(s, p), p.norm() - 0.1, 1e-12);
  }
}

TEST(Superquadric, RadialDistanceSignAndZeroOnSurface) {
  const Superquadric s{Vec3(0.05, 0.03, 0.08), 0.6, 1.3};
  for (double eta = -1.4; eta <= 1.4; eta += 0.2) {
    const Vec3 p = surface_point(s, eta, 0.7);
    EXPECT_NEAR(radial_distance(s, p), 0.0, 1e-9);
    EXPECT_LT(radial_distance(s, 0.9 * p), 0.0);
    EXPECT_GT(radial_distance(s, 1.1 * p), 0.0);
  }
}

TEST(Superquadric, VolumeMatchesClosedForms) {
  // Sphere and ellipsoid: 4/3 pi abc.
  EXPECT_NEAR(volume({Vec3(0.1, 0.1, 0.1), 1, 1}), 4.0 / 3.0 * M_PI * 1e-3, 1e-12);
  EXPECT_NEAR(volume({Vec3(0.1, 0.2, 0.3), 1, 1}), 4.0 / 3.0 * M_PI * 0.006, 1e-12);
  // e1 = 1, e2 = 2 ... a double cone family; e1 = e2 = 2 is the octahedron |x|+|y|+|z| <= 1: 4/3.
  EXPECT_NEAR(volume({Vec3(1, 1, 1), 2, 2}), 4.0 / 3.0, 1e-9);
  // Exponents towards 0 approach the box 8 abc.
  EXPECT_NEAR(volume({Vec3(1, 2, 3), 0.1, 0.1}) / 48.0, 1.0, 0.1);
}
