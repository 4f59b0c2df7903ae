#include "document/commands.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "document/bake.h"
#include "implicit/brush.h"
#include "implicit/sculpt.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "core/files.h"

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

using namespace leman;
using namespace leman::model;

namespace {

const std::string kArm = std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json";

double dof(const Scene& s, const std::string& joint, int d) {
  return s.pose.dofs[s.skeleton.dof_offset(s.skeleton.find(joint)) + d];
}

std::string error_of(Document& doc, const std::string& cmd) {
  try {
    doc.apply(cmd, "cmd:1");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Commands, SetDofUndoRedo) {
  Document doc(load_scene(kArm));
  doc.apply(R"({"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 45})", "t");
  EXPECT_EQ(dof(doc.scene(), "elbow", 0), 45);
  doc.apply(R"({"cmd": "set_dof", "joint": "elbow", "axis": "x", "value": -30})", "t");
  EXPECT_EQ(dof(doc.scene(), "elbow", 1), -30);
  EXPECT_TRUE(doc.undo());
  EXPECT_EQ(dof(doc.scene(), "elbow", 1), 0);
  EXPECT_EQ(dof(doc.scene(), "elbow", 0), 45);
  EXPECT_TRUE(doc.redo());
  EXPECT_EQ(dof(doc.scene(), "elbow", 1), -30);
  EXPECT_FALSE(doc.redo());
  doc.apply(R"({"cmd": "undo"})", "t");
  doc.apply(R"({"cmd": "undo"})", "t");
  EXPECT_FALSE(doc.can_undo());
  EXPECT_TRUE(doc.scene() == load_scene(kArm));
}

TEST(Commands, InvalidCommandsLeaveTheDocumentUnchanged) {
  Document doc(load_scene(kArm));
  const Scene before = doc.scene();
  EXPECT_NE(error_of(doc, R"({"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 170})").find("outside the limits"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_dof", "joint": "elbo", "axis": "z", "value": 1})").find("'elbo' does not exist"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_dof", "joint": "elbow", "axis": "y", "value": 1})").find("no DOF"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_muscle", "muscle": "biceps", "axes": [0.1, 0, 0.1]})").find("muscles[1].axes"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_sim", "friction": -1})").find("simulation.friction"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "remove_key", "time": 0.33})").find("no key"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "explode"})").find("unknown command"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 1, "x": 2})").find("unknown key 'x'"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_dof", "joint": "elbow")").find("malformed JSON"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "undo"})").find("nothing to undo"), std::string::npos);
  EXPECT_EQ(error_of(doc, R"({"cmd": "set_sim", "friction": 0.5})"), "");
  EXPECT_NE(error_of(doc, R"({"cmd": "add_key", "time": 0.9})").find("already exists"), std::string::npos);
  doc.undo();
  EXPECT_TRUE(doc.scene() == before);
}

TEST(Commands, AddKeyRecordsTheCurrentPostureAndRemoveKeyUndoes) {
  Document doc(load_scene(kArm));
  const size_t keys = doc.scene().animation.keys.size();
  doc.apply(R"({"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 77})", "t");
  doc.apply(R"({"cmd": "add_key", "time": 3.0, "ease_in": 0.2})", "t");
  const auto& k = doc.scene().animation.keys;
  ASSERT_EQ(k.size(), keys + 1);
  EXPECT_EQ(k.back().time, 3.0);
  EXPECT_EQ(k.back().joints.at("elbow")[0], 77);
  EXPECT_EQ(k.back().ease_in, 0.2);
  doc.apply(R"({"cmd": "add_key", "time": 0.5, "joints": {"elbow": [30, 10]}})", "t");
  EXPECT_EQ(doc.scene().animation.keys[1].time, 0.5);  // kept sorted
  EXPECT_EQ(doc.scene().animation.keys[1].joints.at("elbow")[1], 10);
  doc.apply(R"({"cmd": "remove_key", "time": 0.5})", "t");
  EXPECT_EQ(doc.scene().animation.keys.size(), keys + 1);
  doc.undo();
  EXPECT_EQ(doc.scene().animation.keys.size(), keys + 2);
}

TEST(Commands, SetMuscleAndSections) {
  Document doc(load_scene(kArm));
  doc.apply(R"({"cmd": "set_muscle", "muscle": "biceps", "axes": [0.04, 0.035, 0.11], "exponents": [0.8, 1.1]})", "t");
  const Muscle& m = doc.scene().muscles[size_t(doc.scene().find_muscle("biceps"))];
  EXPECT_EQ(m.shape.axes, Vec3(0.04, 0.035, 0.11));
  EXPECT_EQ(m.shape.e1, 0.8);
  doc.apply(R"({"cmd": "set_fat", "thickness": 0.008})", "t");
  EXPECT_EQ(doc.scene().fat.thickness, 0.008);
  doc.apply(R"({"cmd": "set_tissue", "stiffness": 1000})", "t");
  EXPECT_EQ(doc.scene().tissue.stiffness, 1000);
  doc.apply(R"({"cmd": "set_sim", "friction": 0.25, "iterations": 6})", "t");
  EXPECT_EQ(doc.scene().simulation.friction, 0.25);
  EXPECT_EQ(doc.scene().simulation.iterations, 6);
}

TEST(Commands, ScriptErrorsNameTheLineAndChangeNothing) {
  Document doc(load_scene(kArm));
  const Scene before = doc.scene();
  int bakes = 0;
  doc.on_bake = [&](const Scene&, const BakeRequest&) { ++bakes; };
  const std::string script =
      "# pose the elbow\n"
      "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": 30}\n"
      "\n"
      "{\"cmd\": \"bake\", \"out\": \"/tmp/never\"}\n"
      "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": 300}\n";
  try {
    run_script(doc, script, "pose.txt");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("pose.txt:5: set_dof:", 0), 0u) << e.what();
  }
  EXPECT_TRUE(doc.scene() == before);
  EXPECT_EQ(bakes, 0);  // validated first: nothing ran
  run_script(doc, script.substr(0, script.rfind("{\"cmd\": \"set_dof\"")), "pose.txt");
  EXPECT_EQ(bakes, 1);
  EXPECT_EQ(dof(doc.scene(), "elbow", 0), 30);
}

// A sculpt command's stroke along the biceps' top (world points of the arm's posture).
const char* kBicepsStroke =
    R"({"cmd": "sculpt", "muscle": "biceps", "brush": "draw", "radius": 0.02, "strength": 0.5, )"
    R"("path": [[0.14, 0.058, 0], [0.18, 0.06, 0], [0.22, 0.058, 0]]})";

const implicit::LevelSet& sculpt_of(const Document& doc, const std::string& muscle) {
  const auto& p = doc.scene().muscles[size_t(doc.scene().find_muscle(muscle))].sculpted;
  if (!p) throw Error("muscle '" + muscle + "' is not sculpted");
  return *p;
}

TEST(Commands, SculptStrokeTouchingNothingChangesNothing) {
  Document doc(load_scene(kArm));
  const Scene before = doc.scene();
  // 1 mm brush 20 cm above the arm: no voxel within reach.
  doc.apply(R"({"cmd": "sculpt", "muscle": "biceps", "brush": "draw", "radius": 0.001, "path": [[0.18, 0.26, 0], [0.2, 0.26, 0]]})", "t");
  EXPECT_TRUE(doc.scene() == before);
  EXPECT_FALSE(doc.scene().muscles[size_t(doc.scene().find_muscle("biceps"))].sculpted);
  // The same on a sculpted muscle: its level set stays the same object, bit for bit.
  doc.apply(kBicepsStroke, "t");
  const auto sculpted = doc.scene().muscles[size_t(doc.scene().find_muscle("biceps"))].sculpted;
  ASSERT_TRUE(sculpted);
  doc.apply(R"({"cmd": "sculpt", "muscle": "biceps", "brush": "smooth", "radius": 0.001, "centre": [0.18, 0.26, 0]})", "t");
  EXPECT_EQ(doc.scene().muscles[size_t(doc.scene().find_muscle("biceps"))].sculpted, sculpted);
}

TEST(Commands, SculptStrokeIsOneUndoStepAndRestoresBitForBit) {
  Document doc(load_scene(kArm));
  const int b = doc.scene().find_muscle("biceps");
  const double v0 = build_rig(doc.scene()).muscle_sets[size_t(b)].volume();
  doc.apply(kBicepsStroke, "t");
  const implicit::LevelSet first = sculpt_of(doc, "biceps");
  const double v1 = first.volume();
  EXPECT_GT(v1, v0 * 1.005);  // a draw stroke raises the surface
  doc.apply(R"({"cmd": "sculpt", "muscle": "biceps", "brush": "carve", "radius": 0.02, "falloff": "sharp", "spacing": 0.1, )"
            R"("path": [[0.15, 0.058, 0], [0.21, 0.058, 0]]})", "t");
  EXPECT_LT(sculpt_of(doc, "biceps").volume(), v1);
  EXPECT_FALSE(implicit::identical(sculpt_of(doc, "biceps"), first));
  ASSERT_TRUE(doc.undo());  // the whole second stroke, at once
  EXPECT_TRUE(implicit::identical(sculpt_of(doc, "biceps"), first));
  ASSERT_TRUE(doc.undo());
  EXPECT_FALSE(doc.scene().muscles[size_t(b)].sculpted);
}

TEST(Commands, SculptStrokeReplaysExactly) {
  const std::string script = std::string(kBicepsStroke) + "\n" +
      R"({"cmd": "sculpt", "muscle": "biceps", "brush": "grab", "radius": 0.03, "path": [[0.18, 0.06, 0], [0.18, 0.07, 0.01]]})" "\n" +
      R"({"cmd": "sculpt", "muscle": "biceps", "brush": "pinch", "radius": 0.02, "falloff": "constant", "centre": [0.17, 0.058, 0]})" "\n";
  Document a(load_scene(kArm)), b(load_scene(kArm));
  run_script(a, script, "a.txt");
  run_script(b, script, "b.txt");
  EXPECT_TRUE(implicit::identical(sculpt_of(a, "biceps"), sculpt_of(b, "biceps")));
  EXPECT_TRUE(a.scene() == b.scene());
}

TEST(Commands, SculptSymmetryMirrorsOntoTheOtherSide) {
  Document doc(load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/gummy.json"));
  const Scene& s = doc.scene();
  const int l = s.find_muscle("l_arm"), r = s.find_muscle("r_arm");
  const double vl = muscle_level_set(s, size_t(l)).volume(), vr = muscle_level_set(s, size_t(r)).volume();
  // A stroke along the top of the left arm, given as world points of the current posture.
  Rig placement;
  place_muscles(s, placement);
  const Aff3 xf = placement.muscle_transforms(s.skeleton.forward(s.pose))[size_t(l)];
  nlohmann::json cmd = {{"cmd", "sculpt"}, {"muscle", "l_arm"}, {"brush", "inflate"}, {"radius", 0.03},
                        {"strength", 0.8}, {"symmetry", {"mirror"}}};
  for (double x : {0.04, 0.08, 0.12}) {
    const Vec3 p = xf * Vec3(x, 0.06, 0);
    cmd["path"].push_back({p.x(), p.y(), p.z()});
  }
  doc.apply(cmd.dump(), "t");
  const double dl = sculpt_of(doc, "l_arm").volume() - vl, dr = sculpt_of(doc, "r_arm").volume() - vr;
  EXPECT_GT(dl, 0.002 * vl);
  // The right arm is the left one mirrored, and so is its stroke: the same volume change.
  EXPECT_NEAR(dr, dl, 0.02 * dl);
  // A muscle without a side has nothing to mirror onto.
  EXPECT_NE(error_of(doc, R"({"cmd": "sculpt", "muscle": "belly", "brush": "draw", "radius": 0.01, "centre": [0, 0.3, 0], "symmetry": ["mirror"]})")
                .find("has no side"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "sculpt", "muscle": "belly", "brush": "draw", "radius": 0.01, "centre": [0, 0.3, 0], "symmetry": ["w"]})")
                .find("unknown symmetry"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "sculpt", "muscle": "belly", "brush": "draw", "radius": 0.01, "path": []})")
                .find("path"), std::string::npos);
}

TEST(Commands, BakeRequestCarriesOverrides) {
  Document doc(load_scene(kArm));
  BakeRequest got;
  doc.on_bake = [&](const Scene&, const BakeRequest& r) { got = r; };
  doc.apply(R"({"cmd": "bake", "out": "o", "fps": 30, "frames": 5})", "t");
  EXPECT_EQ(got.out_dir, "o");
  EXPECT_EQ(got.fps, 30);
  EXPECT_EQ(got.frames, 5);
  EXPECT_NE(error_of(doc, R"({"cmd": "bake", "out": "o", "frames": 0})").find("frames"), std::string::npos);
}

TEST(Commands, SculptIsUndoableAndSavedAsASidecar) {
  Document doc(load_scene(kArm));
  const Scene before = doc.scene();
  const int b = doc.scene().find_muscle("biceps");
  const double v0 = build_rig(doc.scene()).muscle_sets[size_t(b)].volume();
  doc.apply(R"({"cmd": "sculpt", "muscle": "biceps", "brush": "add", "centre": [0.18, 0.058, 0], "radius": 0.02})", "t");
  ASSERT_TRUE(doc.scene().muscles[size_t(b)].sculpted);
  const Rig rig = build_rig(doc.scene());
  EXPECT_GT(rig.muscle_sets[size_t(b)].volume(), v0 * 1.02);
  // The sculpted muscle is queried where the brush was: the bump is inside now.
  const auto joints = doc.scene().skeleton.forward(doc.scene().pose);
  EXPECT_LT(rig.muscles_at(joints).query(Vec3(0.18, 0.062, 0)).distance, 0.0);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_muscle", "muscle": "biceps", "axes": [0.03, 0.03, 0.1]})").find("is sculpted"), std::string::npos);
  doc.apply(R"({"cmd": "set_muscle", "muscle": "biceps", "position": [0.161, 0.028, 0]})", "t");
  EXPECT_TRUE(doc.scene().muscles[size_t(b)].sculpted);  // other edits keep the sculpt

  // Save writes the sidecar next to the scene; loading gives the same document back.
  const std::string dir = "/tmp/leman_sculpt_doc";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  save_scene(dir + "/arm.json", doc.scene());
  ASSERT_TRUE(std::filesystem::exists(dir + "/arm.sculpt.vdb"));
  const Scene loaded = load_scene(dir + "/arm.json");
  EXPECT_EQ(loaded.muscles[size_t(b)].sculpt_file, "arm.sculpt.vdb");
  EXPECT_TRUE(loaded == doc.scene());

  doc.undo();
  doc.undo();
  EXPECT_TRUE(doc.scene() == before);
  EXPECT_FALSE(doc.scene().muscles[size_t(b)].sculpted);

  // A sidecar changed since the save (one byte) is refused before OpenVDB reads it; a scene that
  // records no digest (an older one) reads the file as it is.
  const std::string good = read_file(dir + "/arm.sculpt.vdb");
  std::string flipped = good;
  flipped[flipped.size() / 2] ^= 0x20;
  write_file_atomic(dir + "/arm.sculpt.vdb", flipped);
  try {
    load_scene(dir + "/arm.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("changed or damaged"), std::string::npos) << e.what();
  }
  write_file_atomic(dir + "/arm.sculpt.vdb", good);
  auto j = nlohmann::json::parse(read_file(dir + "/arm.json"));
  ASSERT_TRUE(j["muscles"][1].contains("sculpt_digest"));
  j["muscles"][1].erase("sculpt_digest");
  write_file_atomic(dir + "/old.json", j.dump());
  EXPECT_TRUE(load_scene(dir + "/old.json").muscles[1].sculpted);

  // A missing or corrupt sidecar is an error naming the muscle's key.
  std::filesystem::remove(dir + "/arm.sculpt.vdb");
  try {
    load_scene(dir + "/arm.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("muscles[1].sculpt"), std::string::npos) << e.what();
  }
  write_file_atomic(dir + "/arm.sculpt.vdb", "garbage");
  EXPECT_THROW(load_scene(dir + "/arm.json"), Error);
}

TEST(Commands, SculptStrokesAreChecked) {
  Document doc(load_scene(kArm));
  EXPECT_NE(error_of(doc, R"({"cmd": "sculpt", "muscle": "biceps", "brush": "wobble", "centre": [0, 0, 0], "radius": 0.01})").find("unknown brush"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "sculpt", "muscle": "nope", "brush": "add", "centre": [0, 0, 0], "radius": 0.01})").find("does not exist"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "sculpt", "muscle": "biceps", "brush": "add", "centre": [0, 0], "radius": 0.01})").find("centre"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "sculpt", "muscle": "biceps", "brush": "add", "centre": [0, 0, 0], "radius": -1})").find("radius"), std::string::npos);
  EXPECT_FALSE(doc.can_undo());
}

TEST(Commands, PaintingFatAndTissueIsUndoableAndSaved) {
  Document doc(load_scene(kArm));
  const Rig before = build_rig(doc.scene());
  // A skin vertex on top of the biceps at rest: paint around it.
  long top = 0;
  for (long i = 0; i < before.skin.mesh.vertices.rows(); ++i)
    if (before.skin.mesh.vertices(i, 1) > before.skin.mesh.vertices(top, 1) &&
        std::abs(before.skin.mesh.vertices(i, 0) - 0.18) < 0.02)
      top = i;
  const Vec3 c = before.skin.mesh.vertices.row(top);
  char cmd[256];
  std::snprintf(cmd, sizeof cmd, R"({"cmd": "paint_fat", "mode": "add", "centre": [%.9g, %.9g, %.9g], "radius": 0.03, "amount": 0.006})", c.x(), c.y(), c.z());
  doc.apply(cmd, "t");
  std::snprintf(cmd, sizeof cmd, R"({"cmd": "paint_tissue", "mode": "subtract", "centre": [%.9g, %.9g, %.9g], "radius": 0.03, "amount": 1e9})", c.x(), c.y(), c.z());
  doc.apply(cmd, "t");
  const Rig after = build_rig(doc.scene());
  EXPECT_NEAR(after.skin.fat[top], before.skin.fat[top] + 0.006, 1e-3);
  EXPECT_EQ(after.skin.tissue_stiffness[top], 0.0);  // clamped at zero
  long far = 0;
  for (long i = 0; i < after.skin.mesh.vertices.rows(); ++i)
    if ((Vec3(after.skin.mesh.vertices.row(i)) - c).norm() > 0.1) far = i;
  EXPECT_EQ(after.skin.fat[far], before.skin.fat[far]);
  // Smoothing the painted bump lowers its peak.
  std::snprintf(cmd, sizeof cmd, R"({"cmd": "paint_fat", "mode": "smooth", "centre": [%.9g, %.9g, %.9g], "radius": 0.04, "amount": 1})", c.x(), c.y(), c.z());
  doc.apply(cmd, "t");
  EXPECT_LT(build_rig(doc.scene()).skin.fat[top], after.skin.fat[top]);
  // Saved with the scene; undo takes the strokes back one by one.
  const Scene again = parse_scene(scene_to_json(doc.scene()), "mem", doc.scene().directory);
  EXPECT_EQ(again.fat_paint.size(), 2u);
  EXPECT_TRUE(again == doc.scene());
  doc.undo();
  doc.undo();
  doc.undo();
  EXPECT_TRUE(doc.scene().fat_paint.empty() && doc.scene().tissue_paint.empty());
  EXPECT_NE(error_of(doc, R"({"cmd": "paint_fat", "mode": "thicken", "centre": [0, 0, 0], "radius": 0.03, "amount": 0.01})").find("fat_paint[0].mode"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "paint_fat", "mode": "smooth", "centre": [0, 0, 0], "radius": 0.03, "amount": 2})").find("[0, 1]"), std::string::npos);
}

// A paint stroke along a path is the brush swept along it: a vertex weighs the falloff of its
// distance to the polyline, so the amount is added once along the whole stroke whatever the
// number of points; one point is the one-dab stroke exactly; falloffs and mirror planes apply.
TEST(Commands, PaintStrokesAlongAPathWithFalloffAndSymmetry) {
  Positions v(7, 3);
  v << 0.0, 0.0, 0.0,    // on the path's first point
      0.05, 0.0, 0.0,    // on the path, between its points
      0.10, 0.01, 0.0,   // 1 cm off the last segment
      0.05, 0.02, 0.0,   // 2 cm off the middle (the radius is 0.025)
      0.05, 0.03, 0.0,   // beyond the radius
      -0.05, 0.0, 0.0,   // the mirror image of the second, across x = 0
      0.3, 0.3, 0.3;     // far away
  PaintStroke dab;
  dab.centre = Vec3(0.05, 0, 0);
  dab.radius = 0.025;
  PaintStroke line = dab;
  line.path = {Vec3(0, 0, 0), Vec3(0.04, 0, 0), Vec3(0.07, 0, 0), Vec3(0.1, 0, 0)};
  line.centre = line.path.front();
  const VecX w = paint_weights(line, v);
  EXPECT_DOUBLE_EQ(w[0], 1.0);
  EXPECT_DOUBLE_EQ(w[1], 1.0);
  EXPECT_DOUBLE_EQ(w[2], implicit::falloff(implicit::Falloff::smooth, 0.01 / 0.025));
  EXPECT_DOUBLE_EQ(w[3], implicit::falloff(implicit::Falloff::smooth, 0.02 / 0.025));
  EXPECT_EQ(w[4], 0.0);
  EXPECT_EQ(w[5], 0.0);
  EXPECT_EQ(w[6], 0.0);
  // The same line in two points or in four: the same weights.
  PaintStroke two = line;
  two.path = {Vec3(0, 0, 0), Vec3(0.1, 0, 0)};
  EXPECT_TRUE(paint_weights(two, v).isApprox(w, 1e-12));
  // A one-point path is the dab at that point.
  PaintStroke one = dab;
  one.path = {dab.centre};
  EXPECT_EQ(paint_weights(one, v), paint_weights(dab, v));
  // Falloffs: constant is full out to the rim, sharp below smooth below sphere inside it.
  PaintStroke c = line;
  c.falloff = "constant";
  EXPECT_EQ(paint_weights(c, v)[3], 1.0);
  c.falloff = "sharp";
  const double sharp = paint_weights(c, v)[2];
  c.falloff = "sphere";
  const double sphere = paint_weights(c, v)[2];
  EXPECT_LT(sharp, w[2]);
  EXPECT_GT(sphere, w[2]);
  // Mirrored across x = 0: the image vertex takes the weight of its original; a stroke across
  // the plane is not doubled where the copies overlap.
  PaintStroke mirrored = line;
  mirrored.mirror_x = true;
  const VecX m = paint_weights(mirrored, v);
  EXPECT_DOUBLE_EQ(m[5], w[1]);
  EXPECT_DOUBLE_EQ(m[0], 1.0);
  EXPECT_EQ(m[6], 0.0);
}

TEST(Commands, PaintStrokePathsAreCommandsSavedAndChecked) {
  Document doc(load_scene(kArm));
  const Rig before = build_rig(doc.scene());
  const Positions& rest = before.skin.mesh.vertices;
  // A stroke along the top of the upper arm, mirrored in z (the arm's front and back).
  long top = 0;
  for (long i = 0; i < rest.rows(); ++i)
    if (rest(i, 1) > rest(top, 1) && std::abs(rest(i, 0) - 0.18) < 0.02 && rest(i, 2) > 0.01) top = i;
  const Vec3 c = rest.row(top);
  char cmd[512];
  std::snprintf(cmd, sizeof cmd,
                R"({"cmd": "paint_fat", "mode": "add", "path": [[%.9g, %.9g, %.9g], [%.9g, %.9g, %.9g]], "radius": 0.02, "amount": 0.004, "falloff": "sharp", "symmetry": ["z"]})",
                c.x() - 0.04, c.y(), c.z(), c.x() + 0.04, c.y(), c.z());
  doc.apply(cmd, "t");
  const Rig after = build_rig(doc.scene());
  ASSERT_EQ(doc.scene().fat_paint.size(), 1u);
  const PaintStroke& s = doc.scene().fat_paint[0];
  EXPECT_EQ(s.path.size(), 2u);
  EXPECT_EQ(s.falloff, "sharp");
  EXPECT_TRUE(s.mirror_z && !s.mirror_x && !s.mirror_y);
  // Every vertex changed by exactly amount x weight, and only where the weight is not zero.
  const VecX w = paint_weights(s, rest);
  int changed = 0, mirrored_side = 0;
  for (long i = 0; i < rest.rows(); ++i) {
    EXPECT_NEAR(after.skin.fat[i], before.skin.fat[i] + 0.004 * w[i], 1e-15) << "vertex " << i;
    changed += w[i] > 0;
    mirrored_side += w[i] > 0 && rest(i, 2) < 0;
  }
  EXPECT_GT(changed, 10);
  EXPECT_GT(mirrored_side, 3);
  EXPECT_NEAR(after.skin.fat[top], before.skin.fat[top] + 0.004, 1e-9);  // on the path (to 9 digits)
  // Saved and read back as it was; a one-dab stroke is written as it always was.
  const nlohmann::json saved = nlohmann::json::parse(scene_to_json(doc.scene()));
  EXPECT_EQ(saved["fat_paint"][0]["path"].size(), 2u);
  EXPECT_FALSE(saved["fat_paint"][0].contains("centre"));
  EXPECT_EQ(saved["fat_paint"][0]["symmetry"], nlohmann::json::array({"z"}));
  EXPECT_TRUE(parse_scene(scene_to_json(doc.scene()), "mem", doc.scene().directory) == doc.scene());
  doc.apply(R"({"cmd": "paint_tissue", "mode": "add", "centre": [0.18, 0.06, 0], "radius": 0.05, "amount": 10})", "t");
  const nlohmann::json plain = nlohmann::json::parse(scene_to_json(doc.scene()))["tissue_paint"][0];
  EXPECT_EQ(plain, nlohmann::json::parse(R"({"mode": "add", "centre": [0.18, 0.06, 0], "radius": 0.05, "amount": 10})"));
  doc.undo();
  doc.undo();
  EXPECT_TRUE(doc.scene().fat_paint.empty());
  // Bad strokes name the key and leave the document as it was.
  const auto refused = [&](const std::string& c, const std::string& words) {
    EXPECT_NE(error_of(doc, c).find(words), std::string::npos) << c << "\n" << error_of(doc, c);
  };
  refused(R"({"cmd": "paint_fat", "mode": "add", "radius": 0.03, "amount": 0.01})", "give either 'centre' or 'path'");
  refused(R"({"cmd": "paint_fat", "mode": "add", "centre": [0, 0, 0], "path": [[0, 0, 0]], "radius": 0.03, "amount": 0.01})", "give either 'centre' or 'path'");
  refused(R"({"cmd": "paint_fat", "mode": "add", "path": [], "radius": 0.03, "amount": 0.01})", "fat_paint[0].path: expected 1 to 10000");
  refused(R"({"cmd": "paint_fat", "mode": "add", "path": [[0, 0, 0], [0, "a", 0]], "radius": 0.03, "amount": 0.01})", "fat_paint[0].path[1]");
  refused(R"({"cmd": "paint_fat", "mode": "add", "centre": [0, 0, 0], "radius": 0.03, "amount": 0.01, "falloff": "soft"})", "fat_paint[0].falloff: expected \"smooth\", \"sphere\", \"sharp\" or \"constant\"");
  refused(R"({"cmd": "paint_fat", "mode": "add", "centre": [0, 0, 0], "radius": 0.03, "amount": 0.01, "symmetry": ["w"]})", "fat_paint[0].symmetry[0]");
  refused(R"({"cmd": "paint_fat", "mode": "add", "centre": [0, 0, 0], "radius": 0.03, "amount": 0.01, "symmetry": ["x", "x"]})", "named twice");
  refused(R"({"cmd": "paint_fat", "mode": "add", "centre": [0, 0, 0], "radius": 0.03, "amount": 0.01, "spacing": 2})", "spacing");
  EXPECT_TRUE(doc.scene().fat_paint.empty() && doc.scene().tissue_paint.empty());
  // The work is bounded: 10 000 points over a skin this size, many times over, is refused.
  PaintStroke longest;
  for (int k = 0; k < 10000; ++k) longest.path.push_back(Vec3(0.001 * k, 0, 0));
  longest.amount = 0.001;
  const std::vector<PaintStroke> many(100, longest);
  VecX fat = before.skin.fat;
  std::string refusal;
  try {
    apply_paint(many, before.skin.mesh, fat);
  } catch (const Error& e) {
    refusal = e.what();
  }
  EXPECT_NE(refusal.find("more than 4e9 vertex visits"), std::string::npos) << refusal;
  EXPECT_EQ(fat, before.skin.fat);
}

TEST(Commands, PaintedFatKeepsTheSkinFartherOut) {
  Document doc(load_scene(kArm));
  doc.apply(R"({"cmd": "paint_fat", "mode": "add", "centre": [0.18, 0.06, 0], "radius": 0.05, "amount": 0.008})", "t");
  const Scene& s = doc.scene();
  const Rig rig = build_rig(s);
  BakeOptions opt;
  opt.frames = 2;
  Positions x;
  opt.on_frame = [&](int, double, const Positions& p) { x = p; };
  bake(s, rig, opt);
  const auto joints = s.skeleton.forward(evaluate(s.skeleton, s.animation, 1 / 24.0, &s.pose));
  VecX d;
  Positions g;
  VecXi w;
  rig.muscles_at(joints).query(x, d, g, w);
  int thick = 0;
  for (long i = 0; i < x.rows(); ++i) {
    if (rig.skin.fat[i] < s.fat.thickness + 0.006 || w[i] < 0) continue;
    ++thick;
    EXPECT_GT(d[i], rig.skin.fat[i] - 0.002) << "vertex " << i;
  }
  EXPECT_GT(thick, 5);
}

TEST(Commands, PinsByCommand) {
  Document doc(load_scene(kArm));
  const size_t pins = doc.scene().pins.size();
  doc.apply(R"({"cmd": "add_pin", "joint": "wrist", "radius": 0.03})", "t");
  ASSERT_EQ(doc.scene().pins.size(), pins + 1);
  const Rig rig = build_rig(doc.scene());
  const int wrist = doc.scene().skeleton.find("wrist");
  EXPECT_GT((rig.skin.pin_link.array() == wrist).count(), 0);
  doc.apply(R"({"cmd": "remove_pin", "joint": "wrist"})", "t");
  EXPECT_EQ(doc.scene().pins.size(), pins);
  EXPECT_NE(error_of(doc, R"({"cmd": "remove_pin", "joint": "wrist"})").find("no pin region"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "add_pin", "joint": "toe", "radius": 0.03})").find("'toe' does not exist"), std::string::npos);
}

// The construction steps from an empty scene: joints, a muscle, the skin, a pin, two keys.
TEST(Commands, BuildACharacterFromAnEmptyScene) {
  Document doc(parse_scene(R"({"leman_scene": 1, "skeleton": {"joints": [{"name": "root", "parent": null}]}})",
                           "empty", "/tmp"));
  EXPECT_THROW(build_rig(doc.scene()), Error);  // no muscles yet: no skin
  const char* script = R"(
{"cmd": "add_joint", "name": "shoulder", "parent": "root", "offset": [0, 1.0, 0], "dofs": [{"axis": "z", "min": -90, "max": 90}]}
{"cmd": "add_joint", "name": "elbow", "parent": "shoulder", "offset": [0.3, 0, 0], "dofs": [{"axis": "z", "min": 0, "max": 140}]}
{"cmd": "add_joint", "name": "wrist", "parent": "elbow", "offset": [0.25, 0, 0]}
{"cmd": "add_muscle", "name": "upper", "link": "shoulder", "axes": [0.16, 0.045, 0.045], "position": [0.15, 0, 0]}
{"cmd": "add_muscle", "name": "fore", "link": "elbow", "axes": [0.14, 0.04, 0.04], "position": [0.13, 0, 0]}
{"cmd": "add_pin", "joint": "shoulder", "radius": 0.03}
{"cmd": "add_key", "time": 0}
{"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 90}
{"cmd": "add_key", "time": 1}
)";
  run_script(doc, script, "build.txt");
  const Scene& s = doc.scene();
  EXPECT_EQ(s.skeleton.joints.size(), 4u);
  EXPECT_EQ(s.muscles.size(), 2u);
  EXPECT_EQ(s.animation.keys.size(), 2u);
  const Rig rig = build_rig(s);
  EXPECT_GT(rig.skin.mesh.vertices.rows(), 300);
  EXPECT_GT(rig.skin.pinned_count(), 0);
  // Joints in use cannot be removed; a free leaf can, and undo brings it back.
  EXPECT_THROW(doc.apply(R"({"cmd": "remove_joint", "name": "elbow"})", "t"), Error);   // has a child
  EXPECT_THROW(doc.apply(R"({"cmd": "remove_joint", "name": "shoulder"})", "t"), Error);
  EXPECT_THROW(doc.apply(R"({"cmd": "add_joint", "name": "elbow", "parent": "root"})", "t"), Error);  // twice
  EXPECT_THROW(doc.apply(R"({"cmd": "add_joint", "name": "x", "parent": "nowhere"})", "t"), Error);
  const Scene before = doc.scene();
  doc.apply(R"({"cmd": "remove_joint", "name": "wrist"})", "t");
  EXPECT_EQ(doc.scene().skeleton.joints.size(), 3u);
  ASSERT_TRUE(doc.undo());
  EXPECT_TRUE(doc.scene() == before);
  // New DOFs drop the values keyed for the old ones.
  doc.apply(R"({"cmd": "set_joint", "name": "elbow", "dofs": [{"axis": "z", "min": 0, "max": 150}, {"axis": "y", "min": -10, "max": 10}]})", "t");
  EXPECT_EQ(doc.scene().skeleton.joints[2].dofs.size(), 2u);
  EXPECT_EQ(doc.scene().animation.keys[1].joints.count("elbow"), 0u);
  doc.apply(R"({"cmd": "remove_muscle", "name": "fore"})", "t");
  EXPECT_EQ(doc.scene().muscles.size(), 1u);
  EXPECT_THROW(doc.apply(R"({"cmd": "remove_muscle", "name": "fore"})", "t"), Error);
}

// After an edit the rig reuses what the edit did not touch: level sets of unchanged muscles and
// the generated skin when only pins or paint changed; the result equals a fresh build.
TEST(Commands, RigRebuildReusesWhatDidNotChange) {
  const Scene before = load_scene(kArm);
  const Rig first = build_rig(before);
  Document doc(before);
  doc.apply(R"({"cmd": "add_pin", "joint": "wrist", "radius": 0.03})", "t");
  const Rig pinned = build_rig(doc.scene(), {}, {&before, &first});
  for (size_t m = 0; m < first.muscle_sets.size(); ++m) EXPECT_TRUE(pinned.muscle_sets[m].shares(first.muscle_sets[m]));
  const Rig fresh = build_rig(doc.scene());
  EXPECT_EQ(pinned.skin.mesh.vertices, fresh.skin.mesh.vertices);
  EXPECT_EQ(pinned.skin.pin_link, fresh.skin.pin_link);
  EXPECT_GT(pinned.skin.pinned_count(), first.skin.pinned_count());
  // One muscle changed: only its level set is rebuilt, and the skin is generated anew.
  const Scene pinned_scene = doc.scene();
  doc.apply(R"({"cmd": "set_muscle", "muscle": "hand", "axes": [0.05, 0.03, 0.05]})", "t");
  const Rig moved = build_rig(doc.scene(), {}, {&pinned_scene, &pinned});
  const int hand = doc.scene().find_muscle("hand");
  for (size_t m = 0; m < moved.muscle_sets.size(); ++m)
    EXPECT_EQ(moved.muscle_sets[m].shares(pinned.muscle_sets[m]), int(m) != hand) << m;
  EXPECT_EQ(moved.skin.mesh.vertices, build_rig(doc.scene()).skin.mesh.vertices);
}

TEST(Commands, MoveKeyRetimesAndKeepsOrder) {
  Document doc(load_scene(kArm));
  const Scene before = doc.scene();
  ASSERT_GE(before.animation.keys.size(), 3u);
  const double first = before.animation.keys[0].time, second = before.animation.keys[1].time;
  const double last = before.animation.keys.back().time;
  doc.apply(R"({"cmd": "move_key", "from": )" + std::to_string(first) + R"(, "to": )" + std::to_string(last + 1) + "}", "t");
  const auto& keys = doc.scene().animation.keys;
  EXPECT_EQ(keys.back().time, last + 1);
  EXPECT_EQ(keys.back().joints, before.animation.keys[0].joints);  // the same posture, later
  EXPECT_EQ(keys.front().time, second);
  EXPECT_THROW(doc.apply(R"({"cmd": "move_key", "from": 99, "to": 1})", "t"), Error);
  EXPECT_THROW(doc.apply(R"({"cmd": "move_key", "from": )" + std::to_string(second) + R"(, "to": )" +
                             std::to_string(last) + "}", "t"),
               Error);  // a key is already there
  ASSERT_TRUE(doc.undo());
  EXPECT_TRUE(doc.scene() == before);
}

// New limits on the same axes keep the joint's animation (clamped into them); other axes drop it.
TEST(Commands, NewLimitsKeepTheKeysNewAxesDropThem) {
  Document doc(load_scene(kArm));
  const auto& keys0 = doc.scene().animation.keys;
  ASSERT_EQ(keys0[1].joints.at("elbow"), (std::vector<double>{120, 45}));
  doc.apply(R"({"cmd": "set_joint", "name": "elbow", "dofs": [{"axis": "z", "min": 0, "max": 100}, {"axis": "x", "min": -85, "max": 85}]})", "t");
  const auto& keys = doc.scene().animation.keys;
  EXPECT_EQ(keys[1].joints.at("elbow"), (std::vector<double>{100, 45}));
  EXPECT_EQ(keys[0].joints.at("elbow"), (std::vector<double>{5, 0}));
  EXPECT_EQ(keys[1].joints.at("shoulder"), (std::vector<double>{12, 0, 0}));
  doc.apply(R"({"cmd": "set_joint", "name": "elbow", "dofs": [{"axis": "y", "min": 0, "max": 100}]})", "t");
  for (const auto& k : doc.scene().animation.keys) EXPECT_EQ(k.joints.count("elbow"), 0u);
  ASSERT_TRUE(doc.undo());
  ASSERT_TRUE(doc.undo());
  EXPECT_EQ(doc.scene().animation.keys[1].joints.at("elbow"), (std::vector<double>{120, 45}));
}

// A script runs once: bakes see the scene as it was at their line, a cancel stops a long command
// and leaves the document as it was.
TEST(Commands, ScriptsBakeInOrderAndCancel) {
  Document doc(load_scene(kArm));
  const Scene before = doc.scene();
  std::vector<double> elbow_at_bake;
  doc.on_bake = [&](const Scene& s, const BakeRequest& r) {
    elbow_at_bake.push_back(s.pose.dofs[s.skeleton.dof_offset(s.skeleton.find("elbow"))]);
    EXPECT_EQ(r.frames, 2);
  };
  run_script(doc,
             "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": 30}\n"
             "{\"cmd\": \"bake\", \"out\": \"/tmp/leman_test_never\", \"frames\": 2}\n"
             "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": 60}\n",
             "s.txt");
  ASSERT_EQ(elbow_at_bake.size(), 1u);
  EXPECT_EQ(elbow_at_bake[0], 30.0);
  const Scene& s = doc.scene();
  EXPECT_EQ(s.pose.dofs[s.skeleton.dof_offset(s.skeleton.find("elbow"))], 60.0);
  ASSERT_TRUE(doc.undo());
  ASSERT_TRUE(doc.undo());
  EXPECT_FALSE(doc.can_undo());
  EXPECT_TRUE(doc.scene() == before);

  int calls = 0;
  doc.progress = [&](double, const std::string&) { return ++calls < 2; };
  EXPECT_THROW(run_script(doc, "{\"cmd\": \"refine\", \"factor\": 2}\n", "r.txt"), Cancelled);
  EXPECT_TRUE(doc.scene() == before);
  EXPECT_FALSE(doc.can_undo());
}

// Re-parenting keeps the joint (and so everything below it) where it is in the rest pose, the
// keys and posture follow it by name, and the impossible cases are refused with the reason.
TEST(Commands, SetJointReparentsInPlace) {
  Document doc(load_scene(kArm));
  doc.apply(R"({"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 40})", "t");
  const Scene before = doc.scene();
  const auto rest_before = before.skeleton.forward(before.skeleton.rest_pose());
  doc.apply(R"({"cmd": "set_joint", "name": "wrist", "parent": "shoulder"})", "t");
  const Scene& s = doc.scene();
  const int w = s.skeleton.find("wrist"), sh = s.skeleton.find("shoulder");
  ASSERT_GE(w, 0);
  EXPECT_EQ(s.skeleton.joints[size_t(w)].parent, sh);
  const auto rest = s.skeleton.forward(s.skeleton.rest_pose());
  for (const std::string name : {"clavicle", "shoulder", "elbow", "wrist"}) {
    const Iso3& a = rest_before[size_t(before.skeleton.find(name))];
    const Iso3& b = rest[size_t(s.skeleton.find(name))];
    EXPECT_LT((a.translation() - b.translation()).norm(), 1e-12) << name;
    EXPECT_LT((a.linear() - b.linear()).norm(), 1e-12) << name;
  }
  // The elbow's posture is kept; bending it no longer carries the wrist.
  EXPECT_EQ(dof(s, "elbow", 0), 40);
  const auto posed = s.skeleton.forward(s.pose);
  const Vec3 on_shoulder = posed[size_t(sh)] * (rest[size_t(sh)].inverse() * rest[size_t(w)].translation());
  EXPECT_LT((posed[size_t(w)].translation() - on_shoulder).norm(), 1e-12);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_joint", "name": "shoulder", "parent": "wrist"})").find("its own child"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_joint", "name": "clavicle", "parent": "wrist"})").find("root joint has no parent"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_joint", "name": "wrist", "parent": "wrist"})").find("own parent"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_joint", "name": "wrist", "parent": "nowhere"})").find("'nowhere' does not exist"), std::string::npos);
  EXPECT_NE(error_of(doc, R"({"cmd": "set_joint", "name": "wrist", "parent": 3})").find("must be a string"), std::string::npos);
  doc.undo();
  EXPECT_EQ(doc.scene().skeleton, before.skeleton);
}

// The command layer reads commands as every JSON input is read: deep nesting, bad UTF-8 and huge
// tokens give a short error and leave the document as it was.
TEST(Commands, HostileCommandsAreRefusedBriefly) {
  Document doc(load_scene(kArm));
  const Scene before = doc.scene();
  const std::string deep = "{\"cmd\": \"set_muscle\", \"muscle\": \"biceps\", \"axes\": " + std::string(100000, '[') +
                           std::string(100000, ']') + "}";
  EXPECT_NE(error_of(doc, deep).find("cmd:1: malformed JSON command (column"), std::string::npos);
  EXPECT_NE(error_of(doc, "{\"cmd\": \"set_dof\", \"joint\": \"\xff\"}").find("invalid UTF-8 at byte"), std::string::npos);
  const std::string big = error_of(doc, "{\"cmd\": \"set_dof\", \"joint\": \"" + std::string(10'000'000, 'e') +
                                            "\", \"axis\": \"z\", \"value\": 1}");
  EXPECT_LT(big.size(), 300u);
  EXPECT_NE(big.find("does not exist"), std::string::npos);
  const std::string value = error_of(doc, "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": [\"" +
                                              std::string(10'000'000, 'v') + "\"]}");
  EXPECT_LT(value.size(), 300u);
  EXPECT_NE(value.find("must be a number"), std::string::npos);
  // A nesting within the limit placed where the scene expects a vector is the scene's own error.
  const std::string inner = "{\"cmd\": \"set_muscle\", \"muscle\": \"biceps\", \"axes\": " + std::string(60, '[') +
                            std::string(60, ']') + "}";
  EXPECT_NE(error_of(doc, inner).find("muscles[1].axes: expected [a1, a2, a3]"), std::string::npos) << error_of(doc, inner);
  EXPECT_NE(error_of(doc, R"({"cmd": "sculpt", "muscle": "biceps", "brush": "add", "centre": [1e300, 0, 0], "radius": 0.01})")
                .find("within 1e9 m"),
            std::string::npos);
  EXPECT_TRUE(doc.scene() == before);
  EXPECT_FALSE(doc.can_undo());
}

// Switching the skin to its own layers needs layers: refused when the scene has none (it used to
// be accepted, and then every save and autosave failed).
TEST(Commands, SwitchingToLayersTheSceneDoesNotHaveIsRefused) {
  Document doc(load_scene(kArm));
  const std::string e = error_of(doc, R"({"cmd": "set_skin", "source": "layers"})");
  EXPECT_NE(e.find("\"layers\" needs the skin's own layers"), std::string::npos) << e;
  EXPECT_FALSE(doc.can_undo());
  const std::string d = "/tmp/leman_test_layers_save";
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  EXPECT_NO_THROW(save_scene(d + "/arm.json", doc.scene()));
  std::filesystem::remove_all(d);
}

// Undo keeps steps within a quarter of the memory budget: on a scene with many keys (each step
// a full copy), the oldest steps go; the latest can always be undone.
TEST(Commands, UndoIsBoundedByMemory) {
  Scene s = load_scene(kArm);
  s.animation.keys.clear();
  for (int i = 0; i < 20000; ++i) {
    KeyPosture k;
    k.time = 0.01 * i;
    k.joints["elbow"] = {10, 0};
    k.joints["shoulder"] = {0, 0, 0};
    s.animation.keys.push_back(k);
  }
  const double step = scene_bytes(s);
  EXPECT_GT(step, 4e6);
  ::setenv("LEMAN_MEMORY_LIMIT", "96M", 1);
  Document doc(s);
  for (int i = 0; i < 12; ++i)
    doc.apply("{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": " + std::to_string(i) + "}", "t");
  ::unsetenv("LEMAN_MEMORY_LIMIT");
  EXPECT_GE(doc.undo_steps(), 1u);
  EXPECT_LE(double(doc.undo_steps()) * step, 0.25 * 96 * (1 << 20) + step);
  EXPECT_LT(doc.undo_steps(), 12u);
  EXPECT_TRUE(doc.undo());
  EXPECT_EQ(dof(doc.scene(), "elbow", 0), 10);
}
