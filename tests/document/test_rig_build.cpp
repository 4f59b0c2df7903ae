// Building the rig: its errors name the scene's file and the muscle at fault.
#include "document/rig_build.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/files.h"
#include "document/scene_io.h"

using namespace leman;
using namespace leman::model;

TEST(RigBuild, ErrorsNameTheSceneFileAndTheMuscle) {
  const std::string d = "/tmp/leman_test_rig_build";
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  auto j = nlohmann::json::parse(read_file(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json"));
  j["implicit"]["voxel_size"] = 0.0001;  // the deltoid would need billions of voxels
  write_file_atomic(d + "/fine.json", j.dump());
  try {
    build_rig(load_scene(d + "/fine.json"));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(d + "/fine.json: muscles[0] 'deltoid': level set: a grid of", 0), 0u) << m;
    EXPECT_NE(m.find("increase the voxel size"), std::string::npos) << m;
  }
  std::filesystem::remove_all(d);
}

// Near a joint the anchors follow both links. At rest every anchor is its vertex. With the
// elbow bent 90 degrees (the upper arm still), an anchor blended across the elbow has turned
// about the elbow's centre by its forearm share of those 90 degrees: rigid with the upper arm
// at share 0, with the forearm at 1, in between across the joint. Every other anchor stays rigid
// with its link, and with the blend off every anchor is.
TEST(RigBuild, AnchorsNearAJointFollowBothLinks) {
  Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json");
  const Rig rig = build_rig(s);
  const AnchorBlend& b = rig.anchor_blend;
  const SkinRest& sk = rig.skin;
  const long n = sk.mesh.vertices.rows();
  ASSERT_EQ(b.other.size(), n);
  const int elbow = s.skeleton.find("elbow");
  const std::vector<Iso3> rest = s.skeleton.forward(s.skeleton.rest_pose());
  Pose pose = s.skeleton.rest_pose();
  pose.dofs[s.skeleton.dof_offset(elbow)] = 90;
  const std::vector<Iso3> bent = s.skeleton.forward(pose);
  const Vec3 c0 = rest[size_t(elbow)].translation(), c = bent[size_t(elbow)].translation();
  int across = 0, before = 0, after = 0;
  for (long i = 0; i < n; ++i) {
    const Vec3 x = sk.mesh.vertices.row(i);
    EXPECT_LT((rig.anchor_at(i, rest) - x).norm(), 1e-9) << "vertex " << i;
    const Vec3 rigid = bent[size_t(sk.anchor_link[i])] * Vec3(sk.anchor_local.row(i));
    if (b.other[i] < 0 || b.joint[i] != elbow) {
      if (b.other[i] < 0) EXPECT_LT((rig.anchor_at(i, bent) - rigid).norm(), 1e-12) << "vertex " << i;
      continue;
    }
    ++across;
    ASSERT_GE(b.weight[i], 0.0);
    ASSERT_LE(b.weight[i], 1.0);
    const double forearm = sk.anchor_link[i] == elbow ? 1.0 - b.weight[i] : b.weight[i];
    const Vec3 turned = c + Eigen::AngleAxisd(forearm * EIGEN_PI / 2, Vec3::UnitZ()) * (x - c0);
    EXPECT_LT((rig.anchor_at(i, bent) - turned).norm(), 1e-9) << "vertex " << i;
    // The forearm's share grows along the upper arm's bone: under half before the elbow's
    // centre, over half past it.
    if (x.x() < c0.x() - 1e-3) {
      ++before;
      EXPECT_LT(forearm, 0.5) << "vertex " << i;
    } else if (x.x() > c0.x() + 1e-3) {
      ++after;
      EXPECT_GT(forearm, 0.5) << "vertex " << i;
    }
  }
  EXPECT_GT(before, 50);
  EXPECT_GT(after, 50);
  EXPECT_GT(across, before + after - 1);
  s.tissue.joint_blend = 0;
  EXPECT_EQ(build_rig(s).anchor_blend.blended(), 0);
}

// The joint planes: off by default. With a gap, every free vertex near a joint keeps to the
// planes of the two nearest joints of its link (the nearest first), on the sides it has at
// rest: the upper arm's skin by the elbow on the parent's side, the forearm's on the child's,
// each with its margin (the gap times its distance), which it has at rest. The
// elbow's plane bent 90 degrees about z is the bisector of the bend, through the elbow's centre.
TEST(RigBuild, JointPlanesSplitTheBendBetweenTheTwoLinks) {
  Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json");
  EXPECT_EQ(s.tissue.joint_gap, 0);
  EXPECT_EQ((build_rig(s).anchor_blend.side_joint.array() >= 0).count(), 0);
  s.tissue.joint_gap = 0.1;
  const Rig rig = build_rig(s);
  const AnchorBlend& b = rig.anchor_blend;
  const SkinRest& sk = rig.skin;
  const long n = sk.mesh.vertices.rows();
  ASSERT_EQ(b.side_joint.rows(), n);
  const int elbow = s.skeleton.find("elbow");
  const std::vector<Iso3> rest = s.skeleton.forward(s.skeleton.rest_pose());
  const Vec3 c0 = rest[size_t(elbow)].translation();
  int upper = 0, fore = 0, both = 0;
  for (long i = 0; i < n; ++i) {
    if (sk.pin_link[i] >= 0) {
      EXPECT_EQ(b.side_joint(i, 0), -1) << "vertex " << i;
    }
    EXPECT_TRUE(b.side_joint(i, 0) >= 0 || b.side_joint(i, 1) < 0) << "vertex " << i;  // slot 0 first
    both += b.side_joint(i, 1) >= 0;
    if (b.side_joint(i, 1) >= 0) {
      EXPECT_NE(b.side_joint(i, 0), b.side_joint(i, 1)) << "vertex " << i;
      EXPECT_LE(std::abs(b.side_along(i, 0)), std::abs(b.side_along(i, 1))) << "vertex " << i;
    }
    for (int k = 0; k < 2; ++k) {
      const int j = b.side_joint(i, k);
      if (j < 0) continue;
      Vec3 centre, normal;
      ASSERT_TRUE(rig.side_plane(size_t(j), rest, centre, normal));
      const double along = (Vec3(sk.mesh.vertices.row(i)) - centre).dot(normal);
      EXPECT_NEAR(along, b.side_along(i, k), 1e-12) << "vertex " << i;
      EXPECT_NEAR(b.side_margin(i, k), 0.1 * std::abs(along), 1e-15) << "vertex " << i;
      EXPECT_LE(b.side_margin(i, k), std::abs(along)) << "vertex " << i;  // held at rest
      if (j != elbow) continue;
      const double x = sk.mesh.vertices(i, 0);
      if (x < c0.x() - 1e-6) {
        ++upper;
        EXPECT_LT(b.side_along(i, k), 0) << "vertex " << i;
      } else if (x > c0.x() + 1e-6) {
        ++fore;
        EXPECT_GT(b.side_along(i, k), 0) << "vertex " << i;
      }
    }
  }
  EXPECT_GT(upper, 1000);
  EXPECT_GT(fore, 1000);
  EXPECT_GT(both, 1000);  // the upper arm's skin keeps to the shoulder's plane and the elbow's
  Pose pose = s.skeleton.rest_pose();
  pose.dofs[s.skeleton.dof_offset(elbow)] = 90;
  const std::vector<Iso3> bent = s.skeleton.forward(pose);
  Vec3 centre, normal;
  ASSERT_TRUE(rig.side_plane(size_t(elbow), bent, centre, normal));
  EXPECT_LT((centre - bent[size_t(elbow)].translation()).norm(), 1e-12);
  const Vec3 bone = b.axis[size_t(elbow)];
  EXPECT_LT((normal - (bone + Eigen::AngleAxisd(EIGEN_PI / 2, Vec3::UnitZ()) * bone).normalized()).norm(), 1e-12);
  EXPECT_FALSE(rig.side_plane(0, bent, centre, normal));  // the root has no plane
}
