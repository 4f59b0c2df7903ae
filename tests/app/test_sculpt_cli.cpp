// Sculpting from the command line as a user scripts it: `leman run` with a 50-dab draw stroke on
// the arm's biceps, then `leman info` on the saved scene. The volume rises by the brush's swept
// volume (the dabs' displacement integrated over the biceps' own surface) within 10 %; the same
// stroke with a 1 mm brush 20 cm away changes nothing, and leaves the muscle unsculpted.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <regex>

#include "core/files.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "implicit/brush.h"
#include "run_process.h"

using namespace leman;
namespace fs = std::filesystem;

namespace {

const std::string kArm = std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json";

// The biceps' volume (cm^3) as `leman info SCENE` prints it.
double biceps_volume(const std::string& scene, std::string* line = nullptr) {
  const test::ProcessRun r = test::run_shell(std::string(LEMAN_BINARY) + " info " + scene);
  EXPECT_EQ(r.code, 0) << r.out;
  std::smatch m;
  const std::regex row(R"(\n  biceps +superquadric on shoulder +volume +([0-9.]+) cm\^3([^\n]*))");
  if (!std::regex_search(r.out, m, row)) {
    ADD_FAILURE() << "no biceps row in\n" << r.out;
    return 0;
  }
  if (line) *line = m[2];
  return std::stod(m[1]);
}

}  // namespace

TEST(SculptCli, ADrawStrokeRaisesTheVolumeByWhatItSweeps) {
  const std::string d = test::fresh_folder("leman_sculpt_cli_", "draw");
  fs::copy_file(kArm, d + "/arm.json");
  // Along the top of the biceps (an ellipsoid centred at x = 0.18, y = 0.028, its long axis
  // world x), 10 cm: 51 dabs 2 mm apart.
  const char* stroke =
      R"({"cmd": "sculpt", "muscle": "biceps", "brush": "draw", "radius": 0.02, "strength": 0.5, "spacing": 0.1, )"
      R"("path": [[0.13, 0.05398, 0], [0.18, 0.058, 0], [0.23, 0.05398, 0]]})";
  write_file_atomic(d + "/stroke.txt", std::string(stroke) + "\n");
  const test::ProcessRun run =
      test::run_shell(std::string(LEMAN_BINARY) + " run " + d + "/arm.json --script " + d + "/stroke.txt --save " + d + "/drawn.json");
  ASSERT_EQ(run.code, 0) << run.out;
  const double before = biceps_volume(d + "/arm.json");
  std::string state;
  const double after = biceps_volume(d + "/drawn.json", &state);
  EXPECT_NE(state.find("sculpted"), std::string::npos) << state;
  EXPECT_TRUE(fs::exists(d + "/drawn.sculpt.vdb"));

  // What the stroke sweeps: the same dabs in the biceps' frame, over its surface as it was.
  const model::Scene s = model::load_scene(d + "/arm.json");
  const int b = s.find_muscle("biceps");
  model::Rig placement;
  model::place_muscles(s, placement);
  const Aff3 xf = placement.muscle_transforms(s.skeleton.forward(s.pose))[size_t(b)];
  implicit::BrushSettings brush;
  brush.brush = implicit::Brush::draw;
  brush.radius = 0.02;
  brush.strength = 0.5;
  brush.spacing = 0.1;
  const std::vector<implicit::Dab> dabs = implicit::lay_dabs(
      {xf.inverse() * Vec3(0.13, 0.05398, 0), xf.inverse() * Vec3(0.18, 0.058, 0), xf.inverse() * Vec3(0.23, 0.05398, 0)},
      brush.spacing * brush.radius);
  EXPECT_EQ(dabs.size(), 51u);
  const auto swept = implicit::swept_volume(brush, dabs, model::muscle_level_set(s, size_t(b)));
  ASSERT_TRUE(swept.has_value());
  const double rise = after - before, expected = *swept * 1e6;  // cm^3
  EXPECT_GT(expected, 5.0);
  EXPECT_NEAR(rise / expected, 1.0, 0.10) << "rose " << rise << " cm^3 of " << expected << " swept (" << before
                                          << " -> " << after << ")";
}

TEST(SculptCli, AStrokeThatReachesNothingChangesNothing) {
  const std::string d = test::fresh_folder("leman_sculpt_cli_", "far");
  fs::copy_file(kArm, d + "/arm.json");
  write_file_atomic(d + "/stroke.txt",
                    R"({"cmd": "sculpt", "muscle": "biceps", "brush": "draw", "radius": 0.001, "spacing": 0.1, )"
                    R"("path": [[0.12, 0.258, 0], [0.22, 0.258, 0]]})" "\n");
  const test::ProcessRun run =
      test::run_shell(std::string(LEMAN_BINARY) + " run " + d + "/arm.json --script " + d + "/stroke.txt --save " + d + "/same.json");
  ASSERT_EQ(run.code, 0) << run.out;
  std::string state;
  EXPECT_EQ(biceps_volume(d + "/same.json", &state), biceps_volume(d + "/arm.json"));
  EXPECT_EQ(state.find("sculpted"), std::string::npos) << state;
  EXPECT_FALSE(fs::exists(d + "/same.sculpt.vdb"));
  // The saved scene is the scene read (--save writes it in its canonical form).
  EXPECT_EQ(model::scene_to_json(model::load_scene(d + "/same.json")),
            model::scene_to_json(model::load_scene(d + "/arm.json")));
}
