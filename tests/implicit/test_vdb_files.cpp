// .vdb sidecars as hostile input: what OpenVDB reads is checked before a level set is made of it
// (finite values, a plain voxel scale, voxels within reach, a block table within the budget).
#include <gtest/gtest.h>
#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>

#include <cmath>
#include <functional>
#include <limits>
#include <sstream>

#include "core/error.h"
#include "core/files.h"
#include "implicit/sculpt.h"
#include "implicit/superquadric.h"

using namespace leman;
using namespace leman::implicit;

namespace {

// A small level-set grid of a ball of radius 3 voxels (dx = 0.01 m), as LEMAN writes them.
openvdb::FloatGrid::Ptr ball_grid() {
  openvdb::initialize();
  auto g = openvdb::FloatGrid::create(0.04f);
  g->setTransform(openvdb::math::Transform::createLinearTransform(0.01));
  g->setGridClass(openvdb::GRID_LEVEL_SET);
  g->setName("deltoid");
  auto acc = g->getAccessor();
  for (int i = -6; i <= 6; ++i)
    for (int j = -6; j <= 6; ++j)
      for (int k = -6; k <= 6; ++k) {
        const float d = float((std::sqrt(double(i * i + j * j + k * k)) - 3) * 0.01);
        if (std::abs(d) < 0.04f) acc.setValue({i, j, k}, d);
      }
  return g;
}

std::string bytes_of(openvdb::FloatGrid::Ptr g) {
  std::ostringstream out;
  openvdb::io::Stream(out).write(openvdb::GridPtrVec{g});
  return out.str();
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(VdbFiles, AWellFormedSidecarReadsBackTheSameLevelSet) {
  const auto sets = parse_vdb(bytes_of(ball_grid()), "arm.sculpt.vdb");
  ASSERT_EQ(sets.count("deltoid"), 1u);
  EXPECT_NEAR(sets.at("deltoid").value(Vec3::Zero()), -0.03, 1e-6);
  // Written and read back through files: the same values.
  const std::string path = "/tmp/leman_test_vdb_roundtrip.vdb";
  write_vdb(path, sets);
  EXPECT_TRUE(identical(read_vdb(path).at("deltoid"), sets.at("deltoid")));
  std::remove(path.c_str());
}

TEST(VdbFiles, NonFiniteValuesAreRefusedNamingTheFileTheGridAndTheVoxel) {
  auto g = ball_grid();
  g->tree().setValue({1, 2, 3}, std::numeric_limits<float>::quiet_NaN());
  const std::string e = error_of([&] { parse_vdb(bytes_of(g), "arm.sculpt.vdb"); });
  EXPECT_NE(e.find("arm.sculpt.vdb: grid 'deltoid': the value at voxel (1, 2, 3) is not finite"), std::string::npos) << e;
  auto h = ball_grid();
  h->tree().setValue({0, 0, 0}, std::numeric_limits<float>::infinity());
  EXPECT_NE(error_of([&] { parse_vdb(bytes_of(h), "x.vdb"); }).find("not finite"), std::string::npos);
}

// Two voxels 9 000 voxels apart: a valid file of a few KB whose block table would take tens of
// gigabytes. Refused with the reason before any of it is allocated.
TEST(VdbFiles, VoxelsFarApartAreRefusedBeforeTheirTableIsMade) {
  auto g = ball_grid();
  g->tree().setValue({9000, 9000, 9000}, -0.005f);
  const std::string bytes = bytes_of(g);
  EXPECT_LT(bytes.size(), 100000u);
  const std::string e = error_of([&] { parse_vdb(bytes, "arm.sculpt.vdb"); });
  EXPECT_NE(e.find("arm.sculpt.vdb: grid 'deltoid': level set: a block table over"), std::string::npos) << e;
  EXPECT_NE(e.find("more than the memory budget"), std::string::npos) << e;
}

TEST(VdbFiles, GridsLemanDidNotWriteAreRefused) {
  auto moved = ball_grid();
  moved->setTransform(openvdb::math::Transform::createLinearTransform(0.01));
  moved->transform().postTranslate(openvdb::Vec3d(1, 0, 0));
  EXPECT_NE(error_of([&] { parse_vdb(bytes_of(moved), "x.vdb"); }).find("not a plain voxel scale"), std::string::npos);
  auto fog = ball_grid();
  fog->setGridClass(openvdb::GRID_FOG_VOLUME);
  EXPECT_NE(error_of([&] { parse_vdb(bytes_of(fog), "x.vdb"); }).find("is not a level set"), std::string::npos);
  auto tiny = ball_grid();
  tiny->setTransform(openvdb::math::Transform::createLinearTransform(5e-5));
  EXPECT_NE(error_of([&] { parse_vdb(bytes_of(tiny), "x.vdb"); }).find("outside [0.0001, 1] m"), std::string::npos);
  auto far = ball_grid();
  far->tree().setValue({2000000, 0, 0}, -0.005f);
  EXPECT_NE(error_of([&] { parse_vdb(bytes_of(far), "x.vdb"); }).find("more than 10 km"), std::string::npos);
  EXPECT_NE(error_of([&] { parse_vdb("not a vdb", "x.vdb"); }).find("x.vdb: not a readable .vdb file"), std::string::npos);
}

TEST(VdbFiles, ASidecarThatIsNotARegularFileIsRefused) {
  EXPECT_NE(error_of([&] { read_vdb("/dev/zero"); }).find("not a regular file"), std::string::npos);
  EXPECT_NE(error_of([&] { read_vdb("/tmp"); }).find("is a folder"), std::string::npos);
}

// Grid sizes are checked in double before they become integers: bounds far out, or a voxel too
// small for them, are an error, not an overflow.
TEST(VdbFiles, FieldBoundsTooFarForTheirVoxelsAreRefused) {
  Box3 b;
  b.extend(Vec3(1e9, 0, 0));
  b.extend(Vec3(1e9 + 1, 1, 1));
  const auto e = error_of([&] { LevelSet::from_field([](const Vec3& p) { return p.norm() - 1; }, b, {1e-4, 4e-4}); });
  EXPECT_NE(e.find("too far from the origin for voxels of"), std::string::npos) << e;
}
