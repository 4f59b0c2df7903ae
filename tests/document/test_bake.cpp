#include "document/bake.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "document/rig_build.h"
#include "core/files.h"
#include "mesh/obj_io.h"
#include "mesh/self_intersections.h"
#include "document/scene_io.h"

using namespace leman;
using namespace leman::model;

namespace {
const std::string kArm = std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json";
}

// The default character's whole animation: the acceptance bar of the first slice.
TEST(Bake, DefaultCharacterStaysOutOfTheMusclesAndIsRepeatable) {
  const Scene s = load_scene(kArm);
  const Rig rig = build_rig(s);
  EXPECT_GT(rig.skin.mesh.vertices.rows(), 2000);
  EXPECT_FALSE(mesh::closed_manifold_problem(rig.skin.mesh.vertices, rig.skin.mesh.triangles));

  const std::string dir = "/tmp/leman_test_bake";
  std::filesystem::remove_all(dir);
  std::vector<Positions> first, second;
  BakeOptions opt;
  opt.out_dir = dir;
  opt.on_frame = [&](int, double, const Positions& x) { first.push_back(x); };
  const BakeResult r = bake(s, rig, opt);
  const int frames = default_frame_count(s, s.simulation.fps);
  ASSERT_EQ(int(r.frames.size()), frames);
  EXPECT_EQ(frames, 61);  // 2.5 s at 24 fps
  for (const auto& f : r.frames) {
    EXPECT_TRUE(f.finite) << "t = " << f.time;
    EXPECT_LE(f.max_penetration, 0.5 * s.implicit.voxel_size) << "t = " << f.time;
    EXPECT_EQ(f.steps, f.time == 0 ? 1 : s.simulation.substeps);
  }
  // The elbow flexes: the skin at the last frame differs from the first, and bends.
  EXPECT_GT((first[21] - first[0]).cwiseAbs().maxCoeff(), 0.05);

  // Files: one OBJ per frame with the rig's topology, bake.json with the statistics.
  const mesh::TriMesh last = mesh::read_obj(dir + "/skin_0060.obj");
  EXPECT_EQ(last.triangles, rig.skin.mesh.triangles);
  EXPECT_LT((last.vertices - first.back()).cwiseAbs().maxCoeff(), 1e-6);
  const auto meta = nlohmann::json::parse(read_file(dir + "/bake.json"));
  EXPECT_EQ(meta["voxel_size"].get<double>(), s.implicit.voxel_size);
  ASSERT_EQ(meta["frames"].size(), size_t(frames));
  for (const char* key : {"time", "max_penetration", "max_fat_violation", "steps", "ms", "finite"})
    EXPECT_TRUE(meta["frames"][10].contains(key)) << key;
  // Self-collision is off in this scene: its entry of the step breakdown is there, and exactly 0.
  EXPECT_EQ(meta["frames"][10]["ms_self"].get<double>(), 0.0);
  EXPECT_EQ(meta["mean_step_breakdown_ms"]["self"].get<double>(), 0.0);
  EXPECT_EQ(meta["frames"][10]["ms_strain"].get<double>(), 0.0);  // no strain limit either
  EXPECT_EQ(meta["mean_step_breakdown_ms"]["strain"].get<double>(), 0.0);
  // Each frame's stretch against the rest skin, and the bake's largest: the skin at rest is
  // about its rest size; the largest is that of some frame.
  double most = 0;
  for (const auto& f : meta["frames"]) most = std::max(most, f["stretch"].get<double>());
  EXPECT_NEAR(meta["frames"][0]["stretch"].get<double>(), 1.0, 0.5);
  EXPECT_EQ(meta["max_stretch"].get<double>(), most);

  // The same run again gives the same skin, bit for bit (through the elbow's flexion).
  opt.out_dir.clear();
  opt.frames = 24;
  opt.on_frame = [&](int, double, const Positions& x) { second.push_back(x); };
  bake(s, rig, opt);
  ASSERT_EQ(second.size(), 24u);
  for (size_t f = 0; f < second.size(); ++f) ASSERT_EQ(first[f], second[f]) << "frame " << f;
}

TEST(Bake, FrameOverridesAndCancel) {
  const Scene s = load_scene(kArm);
  const Rig rig = build_rig(s);
  BakeOptions opt;
  opt.frames = 3;
  opt.fps = 12;
  EXPECT_EQ(bake(s, rig, opt).frames.size(), 3u);
  opt.frames = 10;
  opt.progress = [](double f, const std::string&) { return f < 0.3; };
  EXPECT_THROW(bake(s, rig, opt), Cancelled);
}

// The blobby creature: soft-object muscles, a translating root, gravity.
TEST(Bake, BlobbyCreatureStaysOutOfItsMuscles) {
  const Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/gummy.json");
  const Rig rig = build_rig(s);
  EXPECT_GT(rig.skin.mesh.vertices.rows(), 3000);
  EXPECT_EQ(rig.skin_clean.components_dropped, 0);
  const BakeResult r = bake(s, rig, BakeOptions{});
  ASSERT_GT(r.frames.size(), 30u);
  for (const auto& f : r.frames) {
    EXPECT_TRUE(f.finite) << "t = " << f.time;
    EXPECT_LE(f.max_penetration, 0.5 * s.implicit.voxel_size) << "t = " << f.time;
  }
}

// The gummy's first frame turns its shoulders 20 degrees from the rest pose. The settle steps
// start the skin at rest on the rest pose and turn it into that pose, so with self-collision on
// the first frame is free of self-intersections (put straight into the pose, its armpits start
// folded through themselves: 111 pairs) and the skin is on the first pose's muscles.
TEST(Bake, SettleStepsTurnTheRestSkinIntoTheFirstPose) {
  Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/gummy.json");
  s.simulation.self_collision = true;
  const Rig rig = build_rig(s);
  BakeOptions opt;
  opt.frames = 2;
  const BakeResult r = bake(s, rig, opt);
  ASSERT_EQ(r.frames.size(), 2u);
  for (const FrameStats& st : r.frames) {
    EXPECT_EQ(st.self_intersections, 0) << "t = " << st.time;
    EXPECT_LE(st.surface_penetration, 0.5 * s.implicit.voxel_size) << "t = " << st.time;
    EXPECT_EQ(st.max_penetration, 0) << "t = " << st.time;
  }
  // Without settle steps there is no turn: the skin is put straight into the pose, and its
  // armpits cross themselves from the first frame on.
  Scene straight = s;
  straight.simulation.settle_steps = 0;
  opt.frames = 1;
  const BakeResult q = bake(straight, rig, opt);
  ASSERT_EQ(q.frames.size(), 1u);
  EXPECT_GT(q.frames[0].self_intersections, 0);
}

// Abuse: the default animation ten times faster, one step per frame at 1/24 s.
TEST(Bake, TenTimesFasterAtOneStepPerFrameStaysOut) {
  Scene s = load_scene(kArm);
  for (auto& k : s.animation.keys) k.time /= 10;
  s.simulation.substeps = 1;
  const Rig rig = build_rig(s);
  BakeOptions opt;
  opt.frames = 20;
  const BakeResult r = bake(s, rig, opt);
  for (const auto& f : r.frames) {
    EXPECT_TRUE(f.finite) << "t = " << f.time;
    EXPECT_LE(f.max_penetration, 0.5 * s.implicit.voxel_size) << "t = " << f.time;
  }
}

// Abuse: every DOF driven to its upper limit at once, then to its lower limit, and held. The free
// skin stays out; the skin pinned at the clavicle is held there while the deltoid turns under it,
// which is reported apart (the pins win by design).
TEST(Bake, EveryJointAtItsLimitsStaysOut) {
  Scene s = load_scene(kArm);
  KeyPosture rest, upper, lower;
  for (const auto& j : s.skeleton.joints) {
    if (j.dofs.empty()) continue;
    for (const auto& d : j.dofs) {
      rest.joints[j.name].push_back(0.0);
      upper.joints[j.name].push_back(d.max_deg);
      lower.joints[j.name].push_back(d.min_deg);
    }
  }
  upper.time = 0.6;
  KeyPosture hold = upper;
  hold.time = 0.9;
  lower.time = 1.6;
  KeyPosture end = lower;
  end.time = 1.9;
  s.animation.keys = {rest, upper, hold, lower, end};
  s.animation.keys[0].joints["elbow"][0] = 5;  // within the elbow's [0, 150]
  const Rig rig = build_rig(s);
  const BakeResult r = bake(s, rig, BakeOptions{});
  double pinned = 0;
  for (const auto& f : r.frames) {
    EXPECT_TRUE(f.finite) << "t = " << f.time;
    EXPECT_LE(f.max_penetration, 0.5 * s.implicit.voxel_size) << "t = " << f.time;
    pinned = std::max(pinned, f.max_pinned_penetration);
  }
  EXPECT_GT(pinned, 0.5 * s.implicit.voxel_size);  // the clavicle pin overlaps the turning deltoid
}

// A bake stopped part way (a signal in the CLI) resumes to exactly the uninterrupted result.
TEST(Bake, InterruptedBakeResumesToTheSameResult) {
  Scene s = load_scene(kArm);
  set_section(s, "skin", R"({"edge_length": 0.014})", "test");
  const Rig rig = build_rig(s);
  const std::string a = "/tmp/leman_test_resume_a", b = "/tmp/leman_test_resume_b";
  std::filesystem::remove_all(a);
  std::filesystem::remove_all(b);
  BakeOptions full;
  full.out_dir = a;
  full.frames = 9;
  bake(s, rig, full);
  BakeOptions part = full;
  part.out_dir = b;
  part.progress = [](double f, const std::string&) { return f < 0.4; };
  EXPECT_THROW(bake(s, rig, part), Cancelled);
  ASSERT_TRUE(std::filesystem::exists(b + "/resume.bin"));
  const auto partial = nlohmann::json::parse(read_file(b + "/bake.json"));
  EXPECT_EQ(partial["frames"].size(), 4u);  // complete frames and a valid bake.json for them
  EXPECT_FALSE(std::filesystem::exists(b + "/skin_0004.obj"));
  // Resuming an edited scene is refused.
  Scene edited = s;
  edited.simulation.friction = 0.5;
  BakeOptions again = full;
  again.out_dir = b;
  again.resume = true;
  EXPECT_THROW(bake(edited, rig, again), Error);
  const BakeResult r = bake(s, rig, again);
  EXPECT_EQ(r.frames.size(), 9u);
  for (int f = 0; f < 9; ++f) {
    char name[32];
    std::snprintf(name, sizeof name, "/skin_%04d.obj", f);
    EXPECT_EQ(read_file(a + name), read_file(b + name)) << "frame " << f;
  }
  EXPECT_EQ(nlohmann::json::parse(read_file(b + "/bake.json"))["frames"].size(), 9u);
  EXPECT_FALSE(std::filesystem::exists(b + "/resume.bin"));
  EXPECT_THROW(bake(s, rig, again), Error);  // nothing left to resume
}

// Without self-collision, through the flexion to 90 and 120 degrees and both holds: no skin
// triangle goes deeper than half a voxel into any muscle, in any frame, and none grows past three
// times its rest area. The anchors across the elbow turn with both links, and an anchor the
// forearm's muscles cover starts from its skin: rigid anchors, each pushed out of the muscle on
// its own, tore the crease across the forearm's flexors (19 mm deep at 90 degrees, triangles at
// 54 times their rest area).
TEST(Bake, FlexedElbowSkinStaysOutOfTheMusclesTo120Degrees) {
  Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm_flex.json");
  s.simulation.self_collision = false;
  s.tissue.joint_blend = 0.15;  // the blend and the lift alone, without the joint planes
  s.tissue.joint_gap = 0;
  const Rig rig = build_rig(s);
  BakeOptions opt;
  opt.frames = int(3.4 * s.simulation.fps) + 1;  // to the end of the 120-degree hold
  const BakeResult r = bake(s, rig, opt);
  ASSERT_EQ(int(r.frames.size()), opt.frames);
  for (size_t f = 0; f < r.frames.size(); ++f) {
    const FrameStats& st = r.frames[f];
    EXPECT_LE(st.surface_penetration, 0.5 * s.implicit.voxel_size) << "frame " << f;
    EXPECT_LT(st.stretch, 3.0) << "frame " << f;
  }
}

// With the joint planes, through the flexion to 90 and 120 degrees and both holds (no
// self-collision): no triangle of the upper arm's skin passes through one of the forearm's, in
// any frame (exact tests). Each triangle belongs to a link when all three of its vertices keep
// to the elbow's plane on that link's side. Without the planes the two sheets of the crease
// cross each other by some 900 pairs at 90 degrees and 2 700 at 120.
TEST(Bake, JointPlanesKeepTheUpperArmAndForearmSkinApart) {
  Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm_flex.json");
  s.simulation.self_collision = false;
  s.tissue.joint_gap = 0.1;
  const Rig rig = build_rig(s);
  const AnchorBlend& b = rig.anchor_blend;
  const int elbow = s.skeleton.find("elbow");
  const Triangles& t = rig.skin.mesh.triangles;
  std::vector<int> side(size_t(t.rows()), 0);  // -1 upper arm, 1 forearm, 0 neither
  int upper = 0, fore = 0;
  for (long f = 0; f < t.rows(); ++f) {
    int sum = 0;
    for (int k = 0; k < 3; ++k) {
      const long v = t(f, k);
      for (int k = 0; k < 2; ++k)
        if (b.side_joint(v, k) == elbow) sum += b.side_along(v, k) < 0 ? -1 : 1;
    }
    side[size_t(f)] = sum == -3 ? -1 : sum == 3 ? 1 : 0;
    upper += sum == -3;
    fore += sum == 3;
  }
  ASSERT_GT(upper, 1000);
  ASSERT_GT(fore, 1000);
  BakeOptions opt;
  opt.frames = int(3.4 * s.simulation.fps) + 1;  // to the end of the 120-degree hold
  int checked = 0, within = 0;
  opt.on_frame = [&](int frame, double, const Positions& x) {
    ++checked;
    for (const auto& [a, c] : mesh::find_self_intersections(x, t).pairs) {
      within += side[size_t(a)] == side[size_t(c)];
      EXPECT_FALSE(side[size_t(a)] * side[size_t(c)] < 0) << "frame " << frame << ": triangles " << a << ", " << c;
    }
  };
  const BakeResult r = bake(s, rig, opt);
  EXPECT_EQ(checked, opt.frames);
  EXPECT_GT(within, 0);  // the check sees the crossings it does not forbid: each sheet's own folds
  for (const FrameStats& st : r.frames) EXPECT_EQ(st.max_penetration, 0) << "at " << st.time << " s";
}

// The shipped arm_flex (self-collision, anchors blended across the elbow, joint planes), the
// elbow flexed to 90 and 120 degrees and held at each: in every frame to the end of the
// 120-degree hold no two skin triangles pass through each other (exact tests) and none goes
// deeper than half a voxel into any muscle; the skin settles in the 120-degree hold.
TEST(Bake, FlexedElbowHoldsThroughItselfAndTheMusclesTo120Degrees) {
  const Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm_flex.json");
  ASSERT_TRUE(s.simulation.self_collision);
  ASSERT_GT(s.tissue.joint_gap, 0);
  const Rig rig = build_rig(s);
  const BakeResult r = bake(s, rig, BakeOptions{});
  ASSERT_EQ(int(r.frames.size()), default_frame_count(s, s.simulation.fps));
  int settled = 0, checked = 0;
  for (size_t f = 0; f < r.frames.size(); ++f) {
    const FrameStats& st = r.frames[f];
    if (st.time > 3.4 + 1e-9) break;  // the flexion to 150 degrees starts
    ++checked;
    EXPECT_EQ(st.self_intersections, 0) << "frame " << f;
    EXPECT_LE(st.surface_penetration, 0.5 * s.implicit.voxel_size) << "frame " << f;
    if (st.time > 2.6 && st.still && st.still_for >= 0.4) {
      ++settled;
      EXPECT_LT(st.rest_motion, 0.001) << "frame " << f;
    }
  }
  EXPECT_EQ(checked, 82);
  EXPECT_GE(settled, 3);  // the hold is long enough to be measured
  // Self-collision took time in every frame, reported apart from the constraints.
  for (size_t f = 0; f < r.frames.size(); ++f) EXPECT_GT(r.frames[f].ms_self, 0) << "frame " << f;
  const auto meta = nlohmann::json::parse(bake_json(s, r));
  EXPECT_GT(meta["mean_step_breakdown_ms"]["self"].get<double>(), 0);
  EXPECT_GT(meta["frames"][5]["ms_self"].get<double>(), 0);
}
