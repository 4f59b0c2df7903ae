#include "formats/bvh.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <sstream>
#include <set>

#include "core/error.h"
#include "core/files.h"
#include "document/scene_io.h"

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

namespace {

// World positions of the BVH joints at a frame, computed here independently of the importer.
std::vector<leman::Vec3> bvh_positions(const Bvh& b, int f) {
  std::vector<leman::Iso3> w(b.joints.size());
  std::vector<leman::Vec3> out;
  for (size_t i = 0; i < b.joints.size(); ++i) {
    const auto& j = b.joints[i];
    leman::Iso3 l = leman::Iso3::Identity();
    leman::Vec3 t = j.offset;
    leman::Mat3 r = leman::Mat3::Identity();
    for (size_t c = 0; c < j.channels.size(); ++c) {
      const double v = b.motion(f, j.first_channel + int(c));
      const char axis = char(std::tolower(j.channels[c][0]));
      if (j.channels[c][1] == 'r')
        r = r * Eigen::AngleAxisd(v * M_PI / 180, axis == 'x' ? leman::Vec3::UnitX() : axis == 'y' ? leman::Vec3::UnitY() : leman::Vec3::UnitZ()).toRotationMatrix();
      else
        t[j.channels[c][0] - 'X'] = v;
    }
    l.translation() = t;
    l.linear() = r;
    w[i] = j.parent < 0 ? l : w[size_t(j.parent)] * l;
    out.push_back(w[i].translation());
  }
  return out;
}

}  // namespace

// Retargeting onto a skeleton with longer bones: every bone points where the mocap bone points,
// with the target's own lengths.
// A hierarchy 50 000 joints deep overflowed the stack of a recursive reader; it is read with an
// explicit stack, and the scene made from it keeps every parent link.
TEST(Bvh, AHierarchyFiftyThousandDeepIsReadWithoutRecursion) {
  const int depth = 50000;
  std::string text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n";
  for (int i = 0; i < depth - 1; ++i) text += "JOINT j" + std::to_string(i) + "\n{\nOFFSET 0 1 0\nCHANNELS 1 Zrotation\n";
  text += "End Site\n{\nOFFSET 0 1 0\n}\n";
  for (int i = 0; i < depth; ++i) text += "}\n";
  text += "MOTION\nFrames: 1\nFrame Time: 0.04\n";
  for (int c = 0; c < 3 + depth - 1; ++c) text += "0 ";
  text += "\n";
  const Bvh b = parse_bvh(text, "deep.bvh");
  ASSERT_EQ(b.joints.size(), size_t(depth) + 1);
  EXPECT_EQ(b.channel_count, 3 + depth - 1);
  for (size_t i = 1; i < b.joints.size(); ++i) ASSERT_EQ(b.joints[i].parent, int(i) - 1) << i;
  EXPECT_TRUE(b.joints.back().end_site);
  // Unclosed, the same file names its end instead of recursing or reading past it.
  const std::string open = text.substr(0, text.find("}\n}\n"));
  try {
    parse_bvh(open, "open.bvh");
    ADD_FAILURE() << "an unclosed hierarchy was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("open.bvh:"), std::string::npos) << e.what();
  }
}

// A root with 99 999 children named alike took 40 s in a quadratic search for duplicate names,
// and as long again writing their key values (ordered_json's linear key search); both are linear
// now, and every name is unique.
// A root with many children: read and imported in linear time (the quadratic name searches took
// over 80 s on 100 000 children). A take with more joints than a scene may hold is refused, by
// name of the limit, once the file has been read.
TEST(Bvh, AWideRootImportsUpToTheSceneLimitAndIsRefusedPastIt) {
  const auto wide = [](int children) {
    std::string text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n";
    for (int i = 0; i < children; ++i) text += "JOINT c\n{\nOFFSET 0 1 0\nCHANNELS 1 Zrotation\n}\n";
    text += "}\nMOTION\nFrames: 1\nFrame Time: 0.04\n" + std::string(size_t(3 + children) * 2, ' ');
    for (size_t i = text.size() - size_t(3 + children) * 2; i < text.size(); i += 2) text[i] = '0';
    return text;
  };
  const int children = int(kMaxSceneJoints) - 1;
  const Bvh b = parse_bvh(wide(children), "wide.bvh");
  ASSERT_EQ(b.joints.size(), size_t(children) + 1);
  const Scene s = scene_from_bvh(b, BvhImport{}, "wide");
  std::set<std::string> names;
  for (const auto& j : s.skeleton.joints) names.insert(j.name);
  EXPECT_EQ(names.size(), s.skeleton.joints.size());

  const Bvh huge = parse_bvh(wide(99999), "huge.bvh");
  ASSERT_EQ(huge.joints.size(), 100000u);
  try {
    scene_from_bvh(huge, BvhImport{}, "huge");
    FAIL() << "a take of 100 000 joints was made into a scene";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("a scene holds at most"), std::string::npos) << e.what();
  }
}

TEST(Bvh, RetargetingKeepsTheTargetLimbLengthsAndTheBoneDirections) {
  const Bvh b = read_bvh(kCmu + "01_01.bvh");
  BvhImport imp;
  imp.scale = 0.056;
  imp.every = 400;
  Scene target = scene_from_bvh(b, imp, "walk");
  for (auto& j : target.skeleton.joints) {
    j.offset *= 1.3;
    for (auto& d : j.dofs) {  // the zero pose must be inside the limits: it is the alignment pose
      d.min_deg = std::min(d.min_deg, -1.0);
      d.max_deg = std::max(d.max_deg, 1.0);
    }
  }
  target.animation.keys.clear();
  target.pose = target.skeleton.rest_pose();
  RetargetMap map;
  for (size_t i = 0; i < b.joints.size(); ++i)
    if (!b.joints[i].end_site && !b.joints[i].channels.empty()) map.joints.emplace_back(b.joints[i].name, b.joints[i].name);
  map.every = 400;
  map.scale = 0.056 * 1.3;
  const Scene out = retarget_bvh(b, target, map);
  ASSERT_GE(out.animation.keys.size(), 7u);
  const auto& sk = out.skeleton;
  for (const auto& key : out.animation.keys) {
    const int f = int(std::lround(key.time / b.frame_time));
    const auto world = sk.forward(evaluate(sk, out.animation, key.time, &out.pose));
    const auto src = bvh_positions(b, f);
    for (size_t i = 1; i < sk.joints.size(); ++i) {
      const int p = sk.joints[i].parent;
      const leman::Vec3 bone = world[i].translation() - world[size_t(p)].translation();
      EXPECT_NEAR(bone.norm(), sk.joints[i].offset.norm(), 1e-9);  // the target's length
      const leman::Vec3 src_bone = src[i] - src[size_t(p)];
      if (src_bone.norm() < 1e-6) continue;
      EXPECT_GT(bone.normalized().dot(src_bone.normalized()), 1 - 1e-6) << sk.joints[i].name << " frame " << f;
    }
    // The root travels as the mocap root, scaled, from where the target stands.
    const leman::Vec3 travel = 0.056 * 1.3 * (src[0] - bvh_positions(b, 0)[0]);
    EXPECT_LT((world[0].translation() - (sk.joints[0].offset + travel)).norm(), 1e-9);
  }
}

TEST(Bvh, RetargetMapErrorsAreNamed) {
  const Bvh b = read_bvh(kCmu + "01_01.bvh");
  const Scene arm = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json");
  auto error_of = [&](const std::string& text) {
    try {
      retarget_bvh(b, arm, parse_retarget_map(text, "map.json"));
    } catch (const leman::Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of("{").find("map.json: malformed JSON"), std::string::npos);
  EXPECT_NE(error_of(R"({"joints": {}})").find("map.json: joints"), std::string::npos);
  EXPECT_NE(error_of(R"({"joints": {"RightArm": "shoulder"}, "size": 2})").find("size: unknown key"), std::string::npos);
  EXPECT_NE(error_of(R"({"joints": {"RightWing": "shoulder"}})").find("no joint 'RightWing'"), std::string::npos);
  EXPECT_NE(error_of(R"({"joints": {"RightArm": "knee"}})").find("no joint 'knee'"), std::string::npos);
  EXPECT_NE(error_of(R"({"joints": {"RightArm": "shoulder", "RightForeArm": "shoulder"}})").find("mapped twice"),
            std::string::npos);
  // A real map onto the arm: the walk's right arm drives it, within the arm's limits.
  const Scene moved = retarget_bvh(
      b, arm, parse_retarget_map(R"({"joints": {"RightArm": "shoulder", "RightForeArm": "elbow", "RightHand": "wrist"}, "every": 100})", "map.json"));
  EXPECT_GE(moved.animation.keys.size(), 28u);
  EXPECT_EQ(moved.skeleton, arm.skeleton);
}


namespace {

// The take with every OFFSET and the root's position channels divided by `d` (e.g. 2.54: a
// centimetre take in inches).
std::string rescaled(const std::string& text, double d) {
  std::istringstream in(text);
  std::ostringstream out;
  std::string line;
  bool motion = false;
  int header = 0;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string w;
    ls >> w;
    if (w == "MOTION") motion = true;
    if (w == "OFFSET") {
      double x, y, z;
      ls >> x >> y >> z;
      out << "OFFSET " << x / d << " " << y / d << " " << z / d << "\n";
    } else if (motion && header < 3) {
      out << line << "\n";
      ++header;
    } else if (motion) {
      std::istringstream vs(line);
      double v;
      for (int k = 0; vs >> v; ++k) out << (k < 3 ? v / d : v) << " ";
      out << "\n";
    } else {
      out << line << "\n";
    }
  }
  return out.str();
}

// A chain `depth` joints deep, or a root with `children` children, one frame.
std::string generated_bvh(int depth, int children) {
  std::string s = "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n";
  const int n = depth > 0 ? depth : children + 1;
  for (int i = 1; i < n; ++i) {
    s += "JOINT J" + std::to_string(i) + "\n{\nOFFSET 0 0.01 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n";
    if (depth == 0) s += "}\n";
  }
  for (int i = 0; i < (depth > 0 ? depth : 1); ++i) s += "}\n";
  s += "MOTION\nFrames: 1\nFrame Time: 0.01\n";
  for (int i = 0; i < 3 * n; ++i) s += "0 ";
  return s + "\n";
}

}  // namespace

// CMU's 0.056 conversions, centimetre takes and inch takes each come out at a human's height.
TEST(Bvh, AutoScaleTellsTheUnitsApart) {
  const std::string boxing = read_file(kCmu + "Boxing_Toes.bvh");
  struct Take {
    Bvh bvh;
    double factor;
    const char* unit;
  };
  const Take takes[] = {{read_bvh(kCmu + "01_01.bvh"), 0.056, "CMU (0.056)"},
                        {parse_bvh(boxing, "cm.bvh"), 0.01, "centimetres"},
                        {parse_bvh(rescaled(boxing, 2.54), "inch.bvh"), 0.0254, "inches"},
                        {parse_bvh(rescaled(boxing, 100), "m.bvh"), 1.0, "metres"}};
  for (const Take& t : takes) {
    const BvhScale s = auto_bvh_scale(t.bvh);
    EXPECT_EQ(s.factor, t.factor) << t.unit;
    EXPECT_EQ(s.unit, t.unit);
    EXPECT_TRUE(s.plausible) << t.unit;
    EXPECT_GT(s.figure_height, 1.3) << t.unit;
    EXPECT_LT(s.figure_height, 2.0) << t.unit;
    EXPECT_NEAR(s.hip_height, 0.92, 0.08) << t.unit;
  }
  // Boxing_Toes' hips at 91.75 cm: the scene's figure is of human height with no scale given.
  const Scene sc = scene_from_bvh(takes[1].bvh, {}, "boxer");
  Box3 box;
  for (const auto& w : sc.skeleton.forward(sc.skeleton.rest_pose())) box.extend(w.translation());
  EXPECT_NEAR(box.max.y() - box.min.y(), 1.73, 0.1);
  // A figure 5 km tall at any unit is not plausible.
  const BvhScale giant = auto_bvh_scale(parse_bvh(rescaled(boxing, 1e-5), "giant.bvh"));
  EXPECT_FALSE(giant.plausible);
}

// Deep and wide hierarchies are read without recursion, in time linear in their size; the
// limits are errors naming them.
TEST(Bvh, DeepAndWideHierarchiesAndTheirLimits) {
  const Bvh deep = parse_bvh(generated_bvh(50000, 0), "deep.bvh");
  ASSERT_EQ(deep.joints.size(), 50000u);
  EXPECT_EQ(deep.joints.back().parent, 49998);
  EXPECT_EQ(deep.channel_count, 150000);
  const Bvh wide = parse_bvh(generated_bvh(0, 100000), "wide.bvh");
  ASSERT_EQ(wide.joints.size(), 100001u);
  EXPECT_EQ(wide.joints.back().parent, 0);
  const Bvh chain = parse_bvh(generated_bvh(30000, 0), "chain.bvh");
  EXPECT_EQ(chain.joints.size(), 30000u);
  EXPECT_NE(parse_error(generated_bvh(kMaxBvhJoints + 1, 0)).find("more than 200000 joints"), std::string::npos);
  try {
    scene_from_bvh(deep, {}, "deep");
    FAIL() << "a 50 000-joint scene";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("the take has 50000 joints; a scene holds at most 10000"), std::string::npos);
  }
  // A scene at the limit is made (the scene reader's own checks included).
  const Scene s = scene_from_bvh(parse_bvh(generated_bvh(0, kMaxSceneJoints - 1), "w.bvh"), {1.0, 1}, "w");
  EXPECT_EQ(s.skeleton.joints.size(), size_t(kMaxSceneJoints));
  // An unclosed hierarchy names the end of the file.
  EXPECT_NE(parse_error("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\nJOINT b\n{\nOFFSET 0 0 0\nCHANNELS 0\n")
                .find("found the end of the file"),
            std::string::npos);
}
