#include "implicit/blobby.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "implicit/level_set.h"

using namespace leman;
using namespace leman::implicit;

namespace {

LevelSet blob_set(const Blobby& b, double dx) {
  const double clamp = 8 * dx;
  return LevelSet::from_field([b, clamp](const Vec3& p) { return blobby_seed(b, p, clamp); },
                              blobby_bounds(b), {dx, 4 * dx});
}

}  // namespace

TEST(Blobby, FalloffShape) {
  EXPECT_DOUBLE_EQ(soft_falloff(0, 1), 1.0);
  EXPECT_NEAR(soft_falloff(1, 1), 0.0, 1e-15);
  EXPECT_EQ(soft_falloff(1.5, 1), 0.0);
  EXPECT_NEAR(soft_falloff(0.5, 1), 1 - 4.0 / 9 / 64 + 17.0 / 9 / 16 - 22.0 / 9 / 4, 1e-15);
  double prev = 1.0;
  for (double r = 0.01; r < 1; r += 0.01) {
    EXPECT_LT(soft_falloff(r, 1), prev);
    prev = soft_falloff(r, 1);
  }
}

TEST(Blobby, FieldGradientMatchesFiniteDifferences) {
  Blobby b;
  b.keys = {{Vec3(0, 0, 0), 0.05, 1.0}, {Vec3(0.03, 0.01, 0), 0.04, 0.8}};
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-0.05, 0.07);
  for (int i = 0; i < 50; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    Vec3 g;
    blobby_field(b, p, &g);
    for (int k = 0; k < 3; ++k) {
      Vec3 e = Vec3::Zero();
      e[k] = 1e-7;
      const double fd = (blobby_field(b, p + e) - blobby_field(b, p - e)) / 2e-7;
      EXPECT_NEAR(g[k], fd, 1e-5 * std::max(1.0, std::abs(fd)));
    }
  }
}

TEST(Blobby, OneKeyMatchesTheAnalyticSphereRadius) {
  Blobby b;
  b.keys = {{Vec3(0.01, -0.02, 0.005), 0.06, 1.0}};
  b.threshold = 0.5;
  const double r = single_key_radius(0.06, 1.0, 0.5);
  EXPECT_NEAR(b.keys[0].weight * soft_falloff(r, 0.06), 0.5, 1e-12);
  const double dx = 0.002;
  const LevelSet ls = blob_set(b, dx);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 200; ++i) {
    const Vec3 dir = Vec3(u(rng), u(rng), u(rng)).normalized();
    const double rad = r + u(rng) * 3 * dx;
    const Vec3 p = b.keys[0].centre + dir * rad;
    EXPECT_NEAR(ls.value(p), rad - r, dx) << "true distance, not the field";
  }
  EXPECT_NEAR(ls.value(b.keys[0].centre), -r, dx);
  EXPECT_NEAR(ls.volume(), 4.0 / 3.0 * M_PI * r * r * r, 0.03 * ls.volume());
}

TEST(Blobby, OverlappingKeysBlend) {
  Blobby one, two;
  one.keys = {{Vec3(0, 0, 0), 0.05, 1.0}};
  two.keys = {{Vec3(0, 0, 0), 0.05, 1.0}, {Vec3(0.035, 0, 0), 0.05, 1.0}};
  const double dx = 0.002;
  const double v1 = blob_set(one, dx).volume(), v2 = blob_set(two, dx).volume();
  EXPECT_GT(v2, 1.5 * v1);
  // Blending fills the waist: between the keys the field of the pair is inside, although the
  // point is outside each key's own surface.
  const Vec3 waist(0.0175, 0.026, 0);
  const double r = single_key_radius(0.05, 1.0, 0.5);
  EXPECT_GT(waist.norm(), r);
  EXPECT_GT(blobby_field(two, waist), two.threshold);
  EXPECT_LT(blob_set(two, dx).value(waist), 0.0);
}

TEST(Blobby, SingleKeyRadiusEdgeCases) {
  EXPECT_EQ(single_key_radius(0.05, 0.4, 0.5), 0.0);
  EXPECT_NEAR(single_key_radius(0.05, 1e6, 0.5), 0.05, 1e-4);
}
