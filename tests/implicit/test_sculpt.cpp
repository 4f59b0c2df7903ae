#include "implicit/sculpt.h"

#include <gtest/gtest.h>

#include <fstream>

#include "core/error.h"
#include "implicit/superquadric.h"

using namespace leman;
using namespace leman::implicit;

namespace {

LevelSet ball(double r = 0.03, double dx = 0.002) {
  const Superquadric s{Vec3(r, r, r), 1, 1};
  Box3 b;
  b.extend(-s.axes);
  b.extend(s.axes);
  return LevelSet::from_field([s](const Vec3& p) { return radial_distance(s, p); }, b, {dx, 4 * dx});
}

}  // namespace

TEST(Sculpt, AddGrowsAndSubtractShrinks) {
  const LevelSet base = ball();
  const double v0 = base.volume();
  const LevelSet added = sculpt(base, {Brush::add, Vec3(0.03, 0, 0), 0.012, 1.0});
  const LevelSet cut = sculpt(base, {Brush::subtract, Vec3(0.03, 0, 0), 0.012, 1.0});
  EXPECT_GT(added.volume(), v0 * 1.01);
  EXPECT_LT(cut.volume(), v0 * 0.99);
  // Where the brush went: outside became inside, inside became outside; far away nothing moved.
  EXPECT_GT(base.value(Vec3(0.036, 0, 0)), 0);
  EXPECT_LT(added.value(Vec3(0.036, 0, 0)), 0);
  EXPECT_LT(base.value(Vec3(0.025, 0, 0)), 0);
  EXPECT_GT(cut.value(Vec3(0.025, 0, 0)), 0);
  EXPECT_NEAR(added.value(Vec3(-0.03, 0, 0)), base.value(Vec3(-0.03, 0, 0)), 1e-4);
  // The result is a true signed distance with a filled interior, like the original.
  EXPECT_NEAR(added.value(Vec3(0.042, 0, 0)), 0.0, 0.002);
  EXPECT_NEAR(added.value(Vec3::Zero()), -0.03, 0.002);
  EXPECT_EQ(added.exterior_width(), base.exterior_width());
  // Strength scales the brush sphere.
  EXPECT_LT(sculpt(base, {Brush::add, Vec3(0.03, 0, 0), 0.012, 0.5}).volume(), added.volume());
}

TEST(Sculpt, SmoothLowersMeanCurvature) {
  const LevelSet bumpy = sculpt(ball(), {Brush::add, Vec3(0.032, 0, 0), 0.008, 1.0});
  const LevelSet smooth = sculpt(bumpy, {Brush::smooth, Vec3(0.034, 0, 0), 0.02, 1.0});
  EXPECT_LT(mean_abs_curvature(smooth), mean_abs_curvature(bumpy));
  // The untouched side keeps its shape.
  EXPECT_NEAR(smooth.value(Vec3(-0.03, 0, 0)), bumpy.value(Vec3(-0.03, 0, 0)), 5e-4);
}

TEST(Sculpt, StrokesAreChecked) {
  const LevelSet base = ball();
  EXPECT_THROW(sculpt(base, {Brush::add, Vec3::Zero(), -1, 1}), Error);
  EXPECT_THROW(sculpt(base, {Brush::add, Vec3::Zero(), 0.01, 0}), Error);
  EXPECT_THROW(sculpt(base, {Brush::add, Vec3::Zero(), 0.01, 1.5}), Error);
  EXPECT_THROW(sculpt(base, {Brush::subtract, Vec3::Zero(), 0.1, 1}), Error);  // removes it all
  EXPECT_THROW(parse_brush("pinch"), Error);
  EXPECT_EQ(parse_brush("smooth"), Brush::smooth);
}

TEST(Sculpt, VdbRoundTripIsExact) {
  const LevelSet a = sculpt(ball(), {Brush::add, Vec3(0.03, 0.01, 0), 0.01, 1.0});
  const LevelSet b = ball(0.02);
  const std::string path = "/tmp/leman_test_sculpt.vdb";
  write_vdb(path, {{"biceps", a}, {"triceps", b}});
  const auto back = read_vdb(path);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_TRUE(identical(back.at("biceps"), a));
  EXPECT_TRUE(identical(back.at("triceps"), b));
  EXPECT_FALSE(identical(back.at("triceps"), a));
  EXPECT_EQ(back.at("biceps").value(Vec3(0.01, 0.02, 0.003)), a.value(Vec3(0.01, 0.02, 0.003)));
}

TEST(Sculpt, MissingOrCorruptVdbIsAClearError) {
  try {
    read_vdb("/tmp/no_such_leman.vdb");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/tmp/no_such_leman.vdb"), std::string::npos) << e.what();
  }
  const std::string bad = "/tmp/leman_test_corrupt.vdb";
  std::ofstream(bad) << "this is not a vdb file at all";
  EXPECT_THROW(read_vdb(bad), Error);
  // A truncated real file.
  write_vdb("/tmp/leman_test_whole.vdb", {{"m", ball()}});
  std::ifstream in("/tmp/leman_test_whole.vdb", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream("/tmp/leman_test_truncated.vdb", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  EXPECT_THROW(read_vdb("/tmp/leman_test_truncated.vdb"), Error);
}

TEST(Sculpt, WiderBand) {
  const LevelSet base = ball();
  const LevelSet wide = with_band(base, 0.02);
  EXPECT_GE(wide.exterior_width(), 0.0199);
  EXPECT_NEAR(wide.value(Vec3(0.045, 0, 0)), 0.015, 0.002);
  EXPECT_TRUE(identical(with_band(base, 0.001), base));
}
