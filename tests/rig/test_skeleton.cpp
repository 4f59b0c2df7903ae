#include "rig/skeleton.h"

#include <gtest/gtest.h>

#include "core/error.h"

using namespace leman;
using namespace leman::model;

namespace {

// root --(1,0,0)--> a (DOF z) --(2,0,0)--> b (DOFs x, y)
Skeleton chain() {
  Skeleton s;
  Joint root;
  root.name = "root";
  root.translate = true;
  Joint a;
  a.name = "a";
  a.parent = 0;
  a.offset = Vec3(1, 0, 0);
  a.dofs = {{'z', -90, 90}};
  Joint b;
  b.name = "b";
  b.parent = 1;
  b.offset = Vec3(2, 0, 0);
  b.dofs = {{'x', -180, 180}, {'y', -45, 45}};
  s.joints = {root, a, b};
  return s;
}

}  // namespace

TEST(Skeleton, ForwardKinematicsMatchesHandComputedTransforms) {
  const Skeleton s = chain();
  Pose p = s.rest_pose();
  p.dofs << 90, 0, 0;
  auto w = s.forward(p);
  // a at (1,0,0) rotated 90 deg about z: its local x is world y, so b sits at (1, 2, 0).
  EXPECT_TRUE(w[1].translation().isApprox(Vec3(1, 0, 0)));
  EXPECT_TRUE(w[2].translation().isApprox(Vec3(1, 2, 0), 1e-12));
  EXPECT_TRUE((w[2].linear() * Vec3::UnitX()).isApprox(Vec3::UnitY(), 1e-12));

  p.dofs << 90, 90, 30;  // b: x then y (clamped later by limits only in clamp())
  p.root = Vec3(0, 0, 5);
  w = s.forward(p);
  EXPECT_TRUE(w[2].translation().isApprox(Vec3(1, 2, 5), 1e-12));
  // World rotation of b = Rz(90) * Rx(90) * Ry(30); check the image of local z by hand:
  // Ry(30) z = (sin30, 0, cos30); Rx(90) maps (x,y,z) -> (x,-z,y); Rz(90) maps (x,y,z) -> (-y,x,z).
  const Vec3 z1(0.5, 0, std::sqrt(3) / 2);
  const Vec3 z2(z1.x(), -z1.z(), z1.y());
  const Vec3 z3(-z2.y(), z2.x(), z2.z());
  EXPECT_TRUE((w[2].linear() * Vec3::UnitZ()).isApprox(z3, 1e-12));
}

TEST(Skeleton, RestRotationAppliesBeforeDofs) {
  Skeleton s = chain();
  s.joints[1].rest_rotation = Vec3(0, 0, 90);
  Pose p = s.rest_pose();
  p.dofs << -90, 0, 0;  // undoes the rest rotation
  const auto w = s.forward(p);
  EXPECT_TRUE(w[2].translation().isApprox(Vec3(3, 0, 0), 1e-12));
}

TEST(Skeleton, ClampRespectsLimits) {
  const Skeleton s = chain();
  Pose p = s.rest_pose();
  p.dofs << 120, -400, 50;
  s.clamp(p);
  EXPECT_EQ(p.dofs[0], 90);
  EXPECT_EQ(p.dofs[1], -180);
  EXPECT_EQ(p.dofs[2], 45);
  EXPECT_EQ(s.dof_count(), 3);
  EXPECT_EQ(s.dof_offset(2), 1);
  EXPECT_EQ(s.find("b"), 2);
  EXPECT_EQ(s.find("nope"), -1);
}

TEST(Skeleton, ValidateRejectsBadTrees) {
  Skeleton s = chain();
  s.joints[2].name = "a";
  EXPECT_THROW(s.validate(), Error);
  s = chain();
  s.joints[1].parent = 2;
  EXPECT_THROW(s.validate(), Error);
  s = chain();
  s.joints[1].translate = true;
  EXPECT_THROW(s.validate(), Error);
  s = chain();
  s.joints[1].dofs[0].min_deg = 100;
  EXPECT_THROW(s.validate(), Error);
  EXPECT_THROW(s.forward(Pose{VecX::Zero(1), Vec3::Zero()}), Error);
}

// Inverse kinematics on the default arm: a reachable wrist target is reached within the limits,
// an unreachable one gets as close as the limits allow.
#include "rig/ik.h"
#include "document/scene_io.h"

TEST(Ik, ReachesAReachableTargetWithinTheLimits) {
  const leman::model::Scene s =
      leman::model::load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json");
  const auto& sk = s.skeleton;
  const int wrist = sk.find("wrist");
  ASSERT_GE(wrist, 0);
  // A target made by a known posture is reachable.
  leman::model::Pose goal = sk.rest_pose();
  for (long i = 0; i < goal.dofs.size(); ++i) goal.dofs[i] = 0.3 * goal.dofs[i];
  const int elbow = sk.find("elbow");
  goal.dofs[sk.dof_offset(elbow)] = 0.5 * (sk.joints[size_t(elbow)].dofs[0].min_deg + sk.joints[size_t(elbow)].dofs[0].max_deg);
  const leman::Vec3 target = sk.forward(goal)[size_t(wrist)].translation();
  leman::model::Pose p = sk.rest_pose();
  const auto r = leman::model::solve_ik(sk, p, wrist, target);
  EXPECT_LT(r.error, 1e-3);
  for (size_t j = 0; j < sk.joints.size(); ++j)
    for (size_t d = 0; d < sk.joints[j].dofs.size(); ++d) {
      EXPECT_GE(p.dofs[sk.dof_offset(int(j)) + long(d)], sk.joints[j].dofs[d].min_deg);
      EXPECT_LE(p.dofs[sk.dof_offset(int(j)) + long(d)], sk.joints[j].dofs[d].max_deg);
    }
  // Far out of reach: the arm points at it and the error is what the reach leaves.
  leman::model::Pose q = sk.rest_pose();
  const leman::Vec3 far = sk.forward(q)[0].translation() + leman::Vec3(0, 5, 0);
  const auto rf = leman::model::solve_ik(sk, q, wrist, far);
  EXPECT_GT(rf.error, 4.0);
  EXPECT_LT(rf.error, (far - sk.forward(sk.rest_pose())[size_t(wrist)].translation()).norm());
  EXPECT_THROW(leman::model::solve_ik(sk, q, 99, far), leman::Error);
}

// Name lookups are constant time on a large skeleton and stay right when joints are renamed,
// added or removed in place after the index was built.
TEST(Skeleton, FindUsesAnIndexThatFollowsEdits) {
  Skeleton s;
  for (int i = 0; i < 30000; ++i) {
    Joint j;
    j.name = "j" + std::to_string(i);
    j.parent = i - 1;
    s.joints.push_back(j);
  }
  for (int i = 0; i < 30000; ++i) ASSERT_EQ(s.find("j" + std::to_string(i)), i);
  EXPECT_EQ(s.find("nope"), -1);
  s.joints[5].name = "renamed";
  EXPECT_EQ(s.find("renamed"), 5);
  EXPECT_EQ(s.find("j5"), -1);
  Joint extra;
  extra.name = "extra";
  extra.parent = 0;
  s.joints.push_back(extra);
  EXPECT_EQ(s.find("extra"), 30000);
  s.joints.pop_back();
  EXPECT_EQ(s.find("extra"), -1);
  const Skeleton copy = s;
  EXPECT_EQ(copy.find("renamed"), 5);
  EXPECT_EQ(copy.find("j29999"), 29999);
}
