#include "model/bvh.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/error.h"
#include "core/files.h"

using namespace leman;
using namespace leman::model;

namespace {

const std::string kCmu = "/usr/share/assimp/models/BVH/";

// World position of every BVH joint at a frame, straight from the file's definition: translate by
// OFFSET (+ position channels for the root), then rotate by each rotation channel in file order.
std::vector<Vec3> bvh_world(const Bvh& b, int frame, double scale) {
  std::vector<Eigen::Affine3d> w(b.joints.size());
  std::vector<Vec3> out;
  for (size_t i = 0; i < b.joints.size(); ++i) {
    const BvhJoint& j = b.joints[i];
    Eigen::Affine3d local = Eigen::Affine3d::Identity();
    Vec3 t = j.offset;
    Mat3 r = Mat3::Identity();
    for (size_t c = 0; c < j.channels.size(); ++c) {
      const double v = b.motion(frame, j.first_channel + int(c));
      const int axis = j.channels[c][0] - 'X';
      if (j.channels[c][1] == 'p') t[axis] += v;
      else r = r * Eigen::AngleAxisd(v * M_PI / 180, Vec3::Unit(axis)).toRotationMatrix();
    }
    local.translate(t * scale);
    local.rotate(r);
    w[i] = j.parent < 0 ? local : w[size_t(j.parent)] * local;
    out.push_back(w[i].translation());
  }
  return out;
}

std::string parse_error(const std::string& text) {
  try {
    parse_bvh(text, "bad.bvh");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

const char* kSmall = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Knee
  {
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 20 0 0 0 0 90 0 0
1 20 0 0 0 0 -45 0 0
)";

}  // namespace

TEST(Bvh, ParsesASmallFileAndItsChannelOrders) {
  const Bvh b = parse_bvh(kSmall, "small");
  ASSERT_EQ(b.joints.size(), 3u);
  EXPECT_EQ(b.channel_count, 9);
  EXPECT_EQ(b.frames, 2);
  EXPECT_EQ(b.frame_time, 0.5);
  EXPECT_TRUE(b.joints[2].end_site);
  EXPECT_EQ(b.joints[1].channels[1], "Xrotation");
  // Knee bent 90 degrees about z: the foot swings from straight below the knee to +x.
  const auto w = bvh_world(b, 0, 1.0);
  EXPECT_TRUE(w[2].isApprox(Vec3(10, 10, 0), 1e-12)) << w[2].transpose();
}

TEST(Bvh, ImportedSceneReproducesTheMotion) {
  const Bvh b = parse_bvh(kSmall, "small");
  const Scene s = scene_from_bvh(b, {0.01, 1}, "small");
  ASSERT_EQ(s.skeleton.joints.size(), 3u);
  EXPECT_TRUE(s.skeleton.joints[0].translate);
  EXPECT_EQ(s.skeleton.joints[1].dofs[0].axis, 'z');
  EXPECT_EQ(s.animation.keys.size(), 2u);
  for (int f = 0; f < 2; ++f) {
    const auto joints = s.skeleton.forward(evaluate(s.skeleton, s.animation, f * 0.5));
    const auto expect = bvh_world(b, f, 0.01);
    for (size_t j = 0; j < joints.size(); ++j)
      EXPECT_TRUE(joints[j].translation().isApprox(expect[j], 1e-9)) << "frame " << f << " joint " << j;
  }
  EXPECT_GE(s.muscles.size(), 1u);
}

TEST(Bvh, CmuWalkImportsWithTheRightSkeletonAndMotion) {
  const Bvh b = read_bvh(kCmu + "01_01.bvh");
  int real = 0, ends = 0;
  for (const auto& j : b.joints) (j.end_site ? ends : real)++;
  EXPECT_EQ(real, 31);  // ROOT + 30 JOINTs
  EXPECT_EQ(ends, 7);
  EXPECT_EQ(b.frames, 2752);
  EXPECT_NEAR(b.frame_time, 1.0 / 120.0, 1e-6);
  EXPECT_EQ(b.channel_count, 6 + 30 * 3);
  const Scene s = scene_from_bvh(b, {0.056, 4}, "walk");
  // Key postures land on frames 0, 4, 8, ...: at frame 1000 the scene's skeleton puts every joint
  // where the file's own definition does.
  const int frame = 1000;
  const auto joints = s.skeleton.forward(evaluate(s.skeleton, s.animation, frame * b.frame_time));
  const auto expect = bvh_world(b, frame, 0.056);
  ASSERT_EQ(joints.size(), expect.size());
  for (size_t j = 0; j < joints.size(); ++j)
    EXPECT_LT((joints[j].translation() - expect[j]).norm(), 1e-6) << b.joints[j].name;
  // The figure is person-sized in metres.
  Box3 box;
  for (const auto& p : bvh_world(b, 0, 0.056)) box.extend(p);
  EXPECT_GT(box.max.y() - box.min.y(), 1.0);
  EXPECT_LT(box.max.y() - box.min.y(), 2.2);
}

TEST(Bvh, OtherCmuFilesImport) {
  for (const char* f : {"01_03.bvh", "Boxing_Toes.bvh"}) {
    const Bvh b = read_bvh(kCmu + f);
    EXPECT_GT(b.frames, 100) << f;
    EXPECT_NO_THROW(scene_from_bvh(b, {0.056, 8}, "x")) << f;
  }
}

TEST(Bvh, MalformedFilesNameTheLine) {
  const std::string good = kSmall;
  // Truncated motion.
  std::string e = parse_error(good.substr(0, good.size() - 8));
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
  EXPECT_EQ(e.rfind("bad.bvh:", 0), 0u) << e;
  // Wrong channel count.
  std::string t = good;
  t.replace(t.find("CHANNELS 3"), 10, "CHANNELS 4");
  e = parse_error(t);
  EXPECT_NE(e.find("bad.bvh:9: joint 'Knee' declares 4 channels but lists 3"), std::string::npos) << e;
  // Bad number.
  t = good;
  t.replace(t.find("OFFSET 0 -10 0"), 14, "OFFSET 0 -1x0 0");
  e = parse_error(t);
  EXPECT_NE(e.find("bad.bvh:8:"), std::string::npos) << e;
  EXPECT_NE(e.find("'-1x0'"), std::string::npos) << e;
  // A partial extra frame is an error; whole extra frames are ignored with a warning.
  e = parse_error(good + "1 2 3\n");
  EXPECT_NE(e.find("more motion values"), std::string::npos) << e;
  const Bvh extra = parse_bvh(good + "1 20 0 0 0 0 10 0 0\n", "extra.bvh");
  EXPECT_EQ(extra.frames, 2);
  ASSERT_EQ(extra.warnings.size(), 1u);
  EXPECT_NE(extra.warnings[0].find("1 frame(s) past the declared Frames: 2 ignored"), std::string::npos);
  // Missing brace / keyword.
  e = parse_error("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n");
  EXPECT_NE(e.find("bad.bvh:"), std::string::npos) << e;
  EXPECT_NE(parse_error("MOTION\n").find("expected 'HIERARCHY'"), std::string::npos);
  EXPECT_NE(parse_error(good.substr(0, good.find("Frame Time")) + "Frame Time: -1\n").find("positive"), std::string::npos);
}
