// The `leman` executable end to end: exit codes, messages, files written (and not written).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "run_process.h"
#include "core/files.h"

using namespace leman;
namespace fs = std::filesystem;

namespace {

const std::string kArm = std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json";

using CliRun = test::ProcessRun;

CliRun run_leman(const std::string& args) { return test::run_shell(std::string(LEMAN_BINARY) + " " + args); }

std::string fresh_dir(const std::string& name) { return test::fresh_folder("leman_cli_", name); }

}  // namespace

TEST(Cli, HelpAndUsageErrors) {
  EXPECT_EQ(run_leman("--help").code, 0);
  EXPECT_NE(run_leman("--help").out.find("bake SCENE --out DIR"), std::string::npos);
  EXPECT_EQ(run_leman("bake --help").code, 0);
  EXPECT_EQ(run_leman("frobnicate").code, 2);
  const CliRun v = run_leman("--version");
  EXPECT_EQ(v.code, 0);
  EXPECT_EQ(v.out.rfind("leman 0.", 0), 0u) << v.out;
  const CliRun r = run_leman("bake " + kArm);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("--out"), std::string::npos);
  EXPECT_EQ(run_leman("bake " + kArm + " --out /tmp/x --frames -3").code, 2);
}

TEST(Cli, InfoJsonDescribesTheScene) {
  const CliRun r = run_leman("info " + kArm + " --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["joints"].size(), 4u);
  EXPECT_GE(j["muscles"].size(), 4u);
  for (const auto& m : j["muscles"]) {
    EXPECT_GT(m["volume"].get<double>(), 0);
    EXPECT_NEAR(m["volume"].get<double>() / m["analytic_volume"].get<double>(), 1.0, 0.02);
  }
  EXPECT_GT(j["skin"]["vertices"].get<int>(), 2000);
  EXPECT_GE(j["animation"]["duration"].get<double>(), 2.0);
}

TEST(Cli, BrokenSceneFailsClearlyAndWritesNothing) {
  const std::string dir = fresh_dir("broken");
  auto j = nlohmann::json::parse(read_file(kArm));
  j["muscles"][2]["axes"] = {0.1, -2, 0.3};
  write_file_atomic(dir + "/bad.json", j.dump());
  const CliRun r = run_leman("bake " + dir + "/bad.json --out " + dir + "/out");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find(dir + "/bad.json: muscles[2].axes: expected"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir + "/out"));
  write_file_atomic(dir + "/trunc.json", read_file(kArm).substr(0, 300));
  const CliRun t = run_leman("info " + dir + "/trunc.json");
  EXPECT_EQ(t.code, 1);
  EXPECT_NE(t.out.find("malformed JSON"), std::string::npos) << t.out;
}

TEST(Cli, RunScriptSavesOrReportsTheLine) {
  const std::string dir = fresh_dir("run");
  write_file_atomic(dir + "/ok.txt",
                    "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": 60}\n"
                    "{\"cmd\": \"add_key\", \"time\": 3.0}\n"
                    "{\"cmd\": \"set_sim\", \"friction\": 0.2}\n");
  CliRun r = run_leman("run " + kArm + " --script " + dir + "/ok.txt --save " + dir + "/out.json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto saved = nlohmann::json::parse(read_file(dir + "/out.json"));
  EXPECT_EQ(saved["animation"]["keys"].size(), 5u);
  EXPECT_EQ(saved["simulation"]["friction"].get<double>(), 0.2);
  EXPECT_EQ(saved["pose"]["joints"]["elbow"][0].get<double>(), 60);

  write_file_atomic(dir + "/bad.txt",
                    "{\"cmd\": \"set_sim\", \"friction\": 0.2}\n"
                    "{\"cmd\": \"set_dof\", \"joint\": \"knee\", \"axis\": \"z\", \"value\": 1}\n");
  r = run_leman("run " + kArm + " --script " + dir + "/bad.txt --save " + dir + "/bad.json");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find(dir + "/bad.txt:2: set_dof: joint 'knee' does not exist"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir + "/bad.json"));
}

TEST(Cli, BakeWritesFramesAndStatistics) {
  const std::string dir = fresh_dir("bake");
  const CliRun r = run_leman("bake " + kArm + " --out " + dir + " --frames 4 --fps 24");
  ASSERT_EQ(r.code, 0) << r.out;
  for (int f = 0; f < 4; ++f) EXPECT_TRUE(fs::exists(dir + "/skin_000" + std::to_string(f) + ".obj"));
  EXPECT_FALSE(fs::exists(dir + "/skin_0004.obj"));
  const auto meta = nlohmann::json::parse(read_file(dir + "/bake.json"));
  EXPECT_EQ(meta["frames"].size(), 4u);
  EXPECT_GT(meta["voxel_size"].get<double>(), 0);
  EXPECT_GT(meta["rig_ms"].get<double>(), 0);
}

TEST(Cli, RenderWritesAPicture) {
  const std::string dir = fresh_dir("render");
  const CliRun b = run_leman("bake " + kArm + " --out " + dir + "/bake --frames 3");
  ASSERT_EQ(b.code, 0) << b.out;
  const CliRun r = run_leman("render " + kArm + " --bake " + dir + "/bake --time 0.05 --out " + dir +
                      "/a.png --size 320x240");
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string png = read_file(dir + "/a.png");
  ASSERT_GT(png.size(), 1000u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  const CliRun bad = run_leman("render " + kArm + " --bake " + dir + "/nothing --time 0 --out " + dir + "/b.png");
  EXPECT_EQ(bad.code, 1);
  EXPECT_FALSE(fs::exists(dir + "/b.png"));
}

TEST(Cli, ImportBvhMakesALoadableScene) {
  const std::string dir = fresh_dir("bvh");
  const CliRun r = run_leman("import-bvh /usr/share/assimp/models/BVH/01_01.bvh --new " + dir +
                             "/walk.json --scale 0.056 --every 8");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("imported 38 joints, 2752 frames"), std::string::npos) << r.out;
  const CliRun info = run_leman("info " + dir + "/walk.json --json");
  ASSERT_EQ(info.code, 0) << info.out;
  const auto j = nlohmann::json::parse(info.out);
  EXPECT_EQ(j["joints"].size(), 38u);
  EXPECT_GT(j["skin"]["vertices"].get<int>(), 1000);
  EXPECT_NEAR(j["animation"]["duration"].get<double>(), 2751 / 120.0, 1e-3);
  write_file_atomic(dir + "/bad.bvh", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 zero\n");
  const CliRun bad = run_leman("import-bvh " + dir + "/bad.bvh --new " + dir + "/bad.json");
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.out.find("bad.bvh:4: expected an OFFSET coordinate, found 'zero'"), std::string::npos) << bad.out;
  EXPECT_FALSE(fs::exists(dir + "/bad.json"));
}

TEST(Cli, RefineWritesAFinerSceneAndBakeComparesWithTheReference) {
  const std::string d = fresh_dir("refine");
  // A coarse copy of the arm keeps this quick.
  auto scene = nlohmann::json::parse(read_file(kArm));
  scene["skin"]["edge_length"] = 0.016;
  write_file_atomic(d + "/coarse.json", scene.dump());
  EXPECT_EQ(run_leman("refine " + d + "/coarse.json --out " + d + "/fine.json").code, 2);  // no size
  EXPECT_EQ(run_leman("refine " + d + "/coarse.json --factor 2 --edge-length 0.01 --out " + d + "/f.json").code, 2);
  CliRun r = run_leman("refine " + d + "/coarse.json --edge-length 0.00001 --out " + d + "/f.json");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("would give about"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d + "/f.json"));
  r = run_leman("refine " + d + "/coarse.json --factor 2 --out " + d + "/fine.json --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto rep = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  EXPECT_GT(rep["vertices_after"].get<double>(), 3.0 * rep["vertices_before"].get<double>());
  EXPECT_GE(rep["edges_within_0.8_1.33"].get<double>(), 0.95);
  EXPECT_TRUE(fs::exists(d + "/fine.skin.ply"));
  // Re-simulated at the new resolution and compared with the low-resolution bake.
  ASSERT_EQ(run_leman("bake " + d + "/coarse.json --out " + d + "/low --frames 4").code, 0);
  r = run_leman("bake " + d + "/fine.json --out " + d + "/high --frames 6 --reference " + d + "/low");
  EXPECT_EQ(r.code, 1);  // the reference has only 4 frames: refused before simulating
  EXPECT_NE(r.out.find("no frame 4"), std::string::npos) << r.out;
  r = run_leman("bake " + d + "/fine.json --out " + d + "/high --frames 4 --reference " + d + "/low");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto bake = nlohmann::json::parse(read_file(d + "/high/bake.json"));
  ASSERT_TRUE(bake.contains("reference"));
  EXPECT_LT(bake["reference"]["mean_distance"].get<double>(), 0.002);  // same shape
  EXPECT_GE(bake["frames"][0]["reference_mean_distance"].get<double>(), 0.0);
}

namespace {

// The Khronos validator's report on a .glb: no errors, no warnings, no infos.
void expect_valid_glb(const std::string& file) {
  const auto v = test::run_shell("NODE_PATH=" + std::string(LEMAN_NODE_PATH) + " node " + LEMAN_SOURCE_DIR +
                                  "/tests/tools/validate_gltf.js " + file);
  ASSERT_GE(v.code, 0) << v.out;
  ASSERT_NE(v.code, 2) << "the validator did not run: " << v.out;
  const auto report = nlohmann::json::parse(v.out);
  EXPECT_EQ(report["errors"].get<int>(), 0) << file << ": " << v.out;
  EXPECT_EQ(report["warnings"].get<int>(), 0) << file << ": " << v.out;
  EXPECT_EQ(report["infos"].get<int>(), 0) << file << ": " << v.out;
  EXPECT_EQ(v.code, 0) << v.out;
}

}  // namespace

// The default bake exported to glTF passes the Khronos validator; the point cache matches it.
// With --compress (quantised morph targets, a required extension) the file passes too, smaller.
TEST(Cli, DefaultBakeExportsAValidGlbAndAPointCache) {
  const std::string d = fresh_dir("export");
  EXPECT_EQ(run_leman("bake " + kArm + " --out " + d + "/x --format obj,fbx").code, 2);
  CliRun r = run_leman("bake " + kArm + " --out " + d + "/x --compress");
  EXPECT_EQ(r.code, 2);  // nothing to compress without glb
  EXPECT_NE(r.out.find("--compress applies to the glb output"), std::string::npos) << r.out;
  r = run_leman("bake " + kArm + " --out " + d + " --format glb,pc2,ply");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(d + "/skin.glb"));
  EXPECT_TRUE(fs::exists(d + "/skin.pc2"));
  EXPECT_TRUE(fs::exists(d + "/skin_rest.obj"));
  EXPECT_TRUE(fs::exists(d + "/skin_0060.ply"));
  EXPECT_FALSE(fs::exists(d + "/skin_0000.obj"));  // not asked for
  expect_valid_glb(d + "/skin.glb");
  r = run_leman("bake " + kArm + " --out " + d + "/small --format glb --compress");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("quantised morph targets: largest position error"), std::string::npos) << r.out;
  expect_valid_glb(d + "/small/skin.glb");
  EXPECT_LT(fs::file_size(d + "/small/skin.glb"), fs::file_size(d + "/skin.glb") / 2);
}

TEST(Cli, PicturesTurntableSequenceContactSheetAndPlot) {
  const std::string d = fresh_dir("pictures");
  CliRun r = run_leman("bake " + kArm + " --out " + d + "/bake --frames 8 --contact-sheet " + d + "/sheet.png");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(d + "/sheet.png"));
  r = run_leman("render " + kArm + " --bake " + d + "/bake --time 0.2 --turntable 3 --size 160x120 --out " + d + "/turn.png");
  ASSERT_EQ(r.code, 0) << r.out;
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(fs::exists(d + "/turn_000" + std::to_string(i) + ".png"));
  EXPECT_FALSE(fs::exists(d + "/turn_0003.png"));
  r = run_leman("render " + kArm + " --bake " + d + "/bake --frames 2:4 --size 160x120 --out " + d + "/seq");
  ASSERT_EQ(r.code, 0) << r.out;
  for (int i = 2; i <= 4; ++i) EXPECT_TRUE(fs::exists(d + "/seq_000" + std::to_string(i) + ".png"));
  EXPECT_EQ(run_leman("render " + kArm + " --bake " + d + "/bake --frames 2:40 --out " + d + "/x").code, 1);
  EXPECT_EQ(run_leman("render " + kArm + " --frames 2:4 --out " + d + "/x").code, 2);  // needs --bake
  r = run_leman("plot " + d + "/bake --out " + d + "/plot.png");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_GT(fs::file_size(d + "/plot.png"), 5000u);
  r = run_leman("plot " + d + " --out " + d + "/none.png");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("bake.json"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d + "/none.png"));
}

TEST(Cli, ImportBvhRetargetsOntoAnExistingScene) {
  const std::string d = fresh_dir("retarget");
  write_file_atomic(d + "/map.json", R"({"joints": {"RightArm": "shoulder", "RightForeArm": "elbow", "RightHand": "wrist"}, "every": 50})");
  const std::string bvh = "/usr/share/assimp/models/BVH/01_01.bvh";
  CliRun r = run_leman("import-bvh " + bvh + " --scene " + kArm + " --map " + d + "/map.json --out " + d + "/arm_walk.json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto scene = nlohmann::json::parse(read_file(d + "/arm_walk.json"));
  EXPECT_GT(scene["animation"]["keys"].size(), 50u);
  EXPECT_EQ(run_leman("info " + d + "/arm_walk.json").code, 0);
  write_file_atomic(d + "/bad.json", R"({"joints": {"RightArm": "knee"}})");
  r = run_leman("import-bvh " + bvh + " --scene " + kArm + " --map " + d + "/bad.json --out " + d + "/x.json");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("the scene has no joint 'knee'"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d + "/x.json"));
}

// A rigged character from another tool, into folders that do not exist yet: its bones become
// the skeleton, its animation the keys, its mesh the skin; `info` on the file lists its
// animations.
TEST(Cli, ImportModelTakesTheSkeletonTheAnimationAndTheMesh) {
  const std::string d = fresh_dir("import_model");
  const std::string models = "/usr/share/assimp/models/";
  CliRun r = run_leman("info " + models + "FBX/animation_with_skeleton.fbx");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("0 'Armature|ArmatureAction' 0.833 s"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("units      0.01 m per file unit"), std::string::npos) << r.out;
  r = run_leman("import-model " + models + "FBX/animation_with_skeleton.fbx --animation 1 --new " + d + "/x.json");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("no such animation"), std::string::npos) << r.out;
  r = run_leman("import-model " + models + "FBX/animation_with_skeleton.fbx --animation Armature\\|ArmatureAction --new " +
                d + "/new/sub/rig.json");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("height     1.833 m"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--scale 0.0002387 would make it 1.7 m"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("<- keyed"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("fit        skin to the file's mesh at rest: mean"), std::string::npos) << r.out;
  const auto scene = nlohmann::json::parse(read_file(d + "/new/sub/rig.json"));
  EXPECT_EQ(scene["skeleton"]["joints"].size(), 15u);
  EXPECT_EQ(scene["skin"]["source"], "layers");
  EXPECT_EQ(scene["skin"]["mesh"], "rig.skin.ply");
  EXPECT_GE(scene["muscles"].size(), 5u);
  EXPECT_TRUE(fs::exists(d + "/new/sub/rig.source.ply"));
  r = run_leman("info " + d + "/new/sub/rig.json --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto info = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  EXPECT_GT(info["skin"]["vertices"].get<int>(), 1000);
  // A file that is not a model: an error naming it, and nothing written.
  write_file_atomic(d + "/junk.fbx", "this is not a model");
  r = run_leman("import-model " + d + "/junk.fbx --new " + d + "/junk.json");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("junk.fbx"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d + "/junk.json"));
}

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <thread>

// Killed (SIGKILL) at any moment of a save, the scene file is the old one or the new one, whole;
// a finished save keeps the previous version as .bak.
TEST(Cli, KillDuringSaveLeavesAWholeFile) {
  const std::string d = fresh_dir("kill_save");
  const std::string out = d + "/scene.json";
  write_file_atomic(d + "/edit.txt", "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": 40}\n");
  ASSERT_EQ(run_leman("run " + kArm + " --script " + d + "/edit.txt --save " + out).code, 0);
  ASSERT_EQ(run_leman("run " + kArm + " --script " + d + "/edit.txt --save " + out).code, 0);
  EXPECT_TRUE(fs::exists(out + ".bak"));
  EXPECT_EQ(read_file(out + ".bak"), read_file(out));
  const std::string old_text = read_file(out);
  write_file_atomic(d + "/edit2.txt", "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": 80}\n");
  // How long a run takes, to spread the kills over it.
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(run_leman("run " + kArm + " --script " + d + "/edit2.txt --save " + d + "/timing.json").code, 0);
  const double run_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::string new_text;
  int old_seen = 0, new_seen = 0;
  for (int k = 0; k < 16; ++k) {
    write_file_atomic(out, old_text);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      const std::string script = d + "/edit2.txt";
      execl(LEMAN_BINARY, LEMAN_BINARY, "run", kArm.c_str(), "--script", script.c_str(), "--save", out.c_str(),
            static_cast<char*>(nullptr));
      _exit(127);
    }
    std::this_thread::sleep_for(std::chrono::microseconds(long(run_ms * 1000 * (0.5 + 0.6 * k / 15.0))));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    const std::string now = read_file(out);
    ASSERT_NO_THROW(nlohmann::json::parse(now)) << "kill " << k << " left a broken file";
    if (now == old_text) ++old_seen;
    else {
      if (new_text.empty()) new_text = now;
      EXPECT_EQ(now, new_text);
      ++new_seen;
    }
  }
  EXPECT_EQ(old_seen + new_seen, 16);
  EXPECT_GT(old_seen, 0);  // some kills came before the save finished
}

// Starts `leman ARGS` in the background of a shell, sends it `sig` (INT, TERM) once `file`
// exists, and returns what it printed and, last, "status=N": the exit status the shell saw.
CliRun interrupt_once(const std::string& args, const std::string& file, const std::string& sig) {
  return test::run_shell("sh -c '" + std::string(LEMAN_BINARY) + " " + args + " & p=$!; n=0; while [ ! -e " + file +
                         " ] && [ $n -lt 2400 ]; do sleep 0.05; n=$((n+1)); done; kill -" + sig +
                         " $p; wait $p; echo status=$?'");
}

std::string skin_name(size_t f) {
  char name[32];
  std::snprintf(name, sizeof name, "/skin_%04zu.obj", f);
  return name;
}

// bake.json without the timings (and the scene's path, the same here).
nlohmann::json without_timings(const std::string& bake_json) {
  nlohmann::json j = nlohmann::json::parse(read_file(bake_json));
  for (const char* k : {"rig_ms", "setup_ms", "total_ms", "mean_step_ms", "mean_step_breakdown_ms"}) j.erase(k);
  for (auto& f : j["frames"])
    for (const char* k : {"ms", "ms_forces", "ms_solve", "ms_constraints", "ms_self", "ms_strain"}) f.erase(k);
  return j;
}

// The resume command a stopped bake printed, run as printed.
std::string resume_command(const std::string& out) {
  const std::string key = "resume with: ";
  const size_t at = out.find(key);
  if (at == std::string::npos) return "";
  return out.substr(at + key.size(), out.find('\n', at) - at - key.size());
}

// Ctrl-C (SIGINT) during a bake, then SIGTERM during its resume: each stops after a frame with
// the frames so far and a valid bake.json, exits 130 / 143 as the shell sees it, says where it
// stopped and prints the command that resumes; that command finishes the bake, frame for frame
// and statistic for statistic the same as a bake never interrupted.
TEST(Cli, InterruptedBakeSaysHowToResumeAndResumesIdentical) {
  const std::string d = fresh_dir("sigint");
  const std::string args = "bake " + kArm + " --out " + d + " --frames 40";
  const CliRun first = interrupt_once(args, d + "/skin_0005.obj", "INT");
  EXPECT_NE(first.out.find("status=130"), std::string::npos) << first.out;
  const auto partial = nlohmann::json::parse(read_file(d + "/bake.json"));
  const size_t done = partial["frames"].size();
  EXPECT_GE(done, 6u);
  ASSERT_LT(done, 40u) << "the bake finished before the signal";
  for (size_t f = 0; f < done; ++f) EXPECT_TRUE(fs::exists(d + skin_name(f))) << f;
  EXPECT_FALSE(fs::exists(d + skin_name(done)));
  EXPECT_TRUE(fs::exists(d + "/resume.bin"));
  EXPECT_NE(first.out.find("leman bake: stopped by Ctrl-C (SIGINT) after " + std::to_string(done) + " of 40 frames (in " +
                           d + "); resume with: " + LEMAN_BINARY + " bake " + kArm + " --out " + d +
                           " --frames 40 --resume\n"),
            std::string::npos)
      << first.out;
  // The resume, stopped in turn by SIGTERM further on.
  const std::string resume = resume_command(first.out);
  ASSERT_FALSE(resume.empty()) << first.out;
  const CliRun second = interrupt_once(resume.substr(std::string(LEMAN_BINARY).size() + 1), d + skin_name(done + 5), "TERM");
  EXPECT_NE(second.out.find("status=143"), std::string::npos) << second.out;
  const size_t done2 = nlohmann::json::parse(read_file(d + "/bake.json"))["frames"].size();
  EXPECT_GT(done2, done + 5);
  ASSERT_LT(done2, 40u) << "the resumed bake finished before the signal";
  EXPECT_NE(second.out.find("leman bake: stopped by SIGTERM after " + std::to_string(done2) + " of 40 frames"),
            std::string::npos)
      << second.out;
  EXPECT_EQ(resume_command(second.out), resume);  // --resume is not repeated
  const CliRun last = test::run_shell(resume_command(second.out));
  ASSERT_EQ(last.code, 0) << last.out;
  EXPECT_FALSE(fs::exists(d + "/resume.bin"));
  // An uninterrupted bake of the same.
  const std::string ref = fresh_dir("sigint_reference");
  const CliRun whole = run_leman("bake " + kArm + " --out " + ref + " --frames 40");
  ASSERT_EQ(whole.code, 0) << whole.out;
  for (size_t f = 0; f < 40; ++f) EXPECT_EQ(read_file(d + skin_name(f)), read_file(ref + skin_name(f))) << "frame " << f;
  EXPECT_FALSE(fs::exists(d + skin_name(40)));
  EXPECT_EQ(without_timings(d + "/bake.json"), without_timings(ref + "/bake.json"));
}

// Stopped before its first frame (while its rig is built), a bake has nothing to resume from and
// says to start again, without --resume; the command it prints quotes what the shell must (here a
// folder with a space) and runs as printed.
TEST(Cli, BakeStoppedBeforeAFrameSaysToStartAgain) {
  const std::string d = fresh_dir("sigint_early");
  const std::string out = d + "/out dir";
  // Once the rig's first progress line is out (the handlers are in place by then).
  const std::string log = d + "/log";
  const CliRun r = test::run_shell("sh -c '" + std::string(LEMAN_BINARY) + " bake " + kArm + " --frames 3 --out \"" +
                                   out + "\" >" + log + " 2>&1 & p=$!; n=0; until grep -q \"%\" " + log +
                                   " || [ $n -gt 2400 ]; do sleep 0.01; n=$((n+1)); done; kill -INT $p; wait $p; "
                                   "echo status=$?'");
  const std::string early = read_file(log);
  EXPECT_NE(r.out.find("status=130"), std::string::npos) << r.out << early;
  const std::string again = std::string(LEMAN_BINARY) + " bake " + kArm + " --frames 3 --out '" + out + "'";
  EXPECT_NE(early.find("leman bake: stopped by Ctrl-C (SIGINT) with nothing to resume from; start again with: " +
                       again + "\n"),
            std::string::npos)
      << early;
  EXPECT_EQ(early.find("frame 0"), std::string::npos) << early;
  EXPECT_FALSE(fs::exists(out + "/resume.bin"));
  const CliRun whole = test::run_shell(again);
  ASSERT_EQ(whole.code, 0) << whole.out;
  EXPECT_EQ(nlohmann::json::parse(read_file(out + "/bake.json"))["frames"].size(), 3u);
}

// `render` without a bake simulates up to T with a progress line on stderr, as bake does; Ctrl-C
// stops it with status 130 and no picture.
TEST(Cli, RenderShowsProgressWhileItSimulatesAndStopsOnCtrlC) {
  const std::string d = fresh_dir("render_progress");
  const CliRun r = run_leman("render " + kArm + " --time 1 --out " + d + "/a.png --size 64x48");
  ASSERT_EQ(r.code, 0) << r.out;
  // A line per tenth in a log (stderr is not a terminal here): the rig, then the frames up to T.
  EXPECT_NE(r.out.find("100.0%  rig ready"), std::string::npos) << r.out;
  size_t lines = 0;
  for (size_t at = r.out.find("%  simulating to t = 1 s: frame "); at != std::string::npos;
       at = r.out.find("%  simulating to t = 1 s: frame ", at + 1))
    ++lines;
  EXPECT_GE(lines, 10u) << r.out;
  EXPECT_NE(r.out.find("100.0%  simulating to t = 1 s: frame 24\n"), std::string::npos) << r.out;
  EXPECT_LT(r.out.find("simulating to t"), r.out.find("rendered " + d + "/a.png")) << r.out;
  EXPECT_TRUE(fs::exists(d + "/a.png"));
  // Interrupted once the simulation shows progress: no picture.
  const std::string log = d + "/log";
  const CliRun stopped = test::run_shell("sh -c '" + std::string(LEMAN_BINARY) + " render " + kArm +
                                         " --time 4 --out " + d + "/b.png >" + log + " 2>&1 & p=$!; n=0; until grep -q " +
                                         "\"simulating to t = 4 s: frame\" " + log +
                                         " || [ $n -gt 2400 ]; do sleep 0.05; n=$((n+1)); done; kill -INT $p; wait $p; "
                                         "echo status=$?'");
  EXPECT_NE(stopped.out.find("status=130"), std::string::npos) << stopped.out << read_file(log);
  EXPECT_NE(read_file(log).find("leman render: stopped by Ctrl-C (SIGINT) before it finished\n"), std::string::npos)
      << read_file(log);
  EXPECT_FALSE(fs::exists(d + "/b.png"));
}

// A long run of random postures within the limits: memory stays flat once warmed up, and every
// frame's free skin is within the penetration bar.
TEST(Cli, SoakKeepsMemoryFlatAndTheSkinOut) {
  // AddressSanitizer holds freed blocks in a quarantine of up to 256 MiB, which grows the RSS by
  // design; without it, freed memory is reused as in the plain build, and the bar means the same.
  std::string env;
#if defined(__has_feature)
#if __has_feature(address_sanitizer)
  env = "ASAN_OPTIONS=\"${ASAN_OPTIONS}:quarantine_size_mb=0:thread_local_quarantine_size_kb=0\" ";
#endif
#endif
  const CliRun r = test::run_shell(env + LEMAN_BINARY + " soak " + kArm + " --frames 150 --key-every 0.3 --seed 7 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  EXPECT_EQ(j["frames"], 150);
  EXPECT_EQ(j["keys"], 22);  // 6.25 s every 0.3 s, both ends
  EXPECT_EQ(j["nonfinite_frames"], 0);
  EXPECT_EQ(j["frames_over_bar"], 0) << j.dump(2);
  EXPECT_LE(j["max_penetration"].get<double>(), j["penetration_bar"].get<double>());
  EXPECT_LT(j["rss_growth_mib"].get<double>(), 4.0) << j.dump(2);
  EXPECT_GE(j["rss_samples"].size(), 40u);
  const CliRun bad = run_leman("soak " + kArm + " --frames 0");
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("--frames"), std::string::npos) << bad.out;
}

// `bench sim --self-collision` turns the skin's self-collision on for the measurement, with its
// own entry in the step breakdown; --no-self-collision turns off a scene's, and the entry is 0.
TEST(Cli, BenchSelfCollisionHasItsOwnBreakdownEntry) {
  const CliRun on = run_leman("bench sim --repeats 1 --iterations 2 --self-collision --json");
  ASSERT_EQ(on.code, 0) << on.out;
  const auto j = nlohmann::json::parse(on.out.substr(on.out.find('{')));
  EXPECT_EQ(j["sim"]["self_collision"], true);
  EXPECT_GT(j["sim"]["self_thickness"].get<double>(), 0);
  EXPECT_LE(j["sim"]["self_thickness"].get<double>(), 0.001);  // the default: at most 1 mm
  EXPECT_GT(j["sim"]["breakdown_ms"]["self"].get<double>(), 0) << j.dump(2);
  EXPECT_GT(j["sim"]["breakdown_ms"]["constraints"].get<double>(), 0);

  const std::string flex = std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm_flex.json";
  const CliRun off = run_leman("bench sim --repeats 1 --iterations 2 --no-self-collision --scene " + flex);
  ASSERT_EQ(off.code, 0) << off.out;
  EXPECT_NE(off.out.find("no self-collision"), std::string::npos) << off.out;
  EXPECT_NE(off.out.find(", self 0.00, strain 0.00 ms"), std::string::npos) << off.out;  // both off

  const CliRun both = run_leman("bench sim --self-collision --no-self-collision");
  EXPECT_EQ(both.code, 2) << both.out;
  EXPECT_NE(both.out.find("exclude each other"), std::string::npos) << both.out;
  const CliRun help = run_leman("bench --help");
  EXPECT_NE(help.out.find("--self-collision"), std::string::npos) << help.out;
}

// The benchmark on a skin re-meshed to a requested size reports that size and finite rates.
TEST(Cli, BenchAtARequestedSkinSize) {
  const CliRun r = run_leman("bench all --repeats 1 --vertices 2500 --iterations 3 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  ASSERT_EQ(j["sizes"].size(), 1u);
  const auto& s = j["sizes"][0];
  EXPECT_NEAR(s["vertices"].get<double>(), 2500, 500) << s.dump(2);
  EXPECT_EQ(s["sim"]["vertices"], s["vertices"]);
  EXPECT_DOUBLE_EQ(s["sim"]["dt"].get<double>(), 1.0 / 60);
  EXPECT_EQ(s["sim"]["iterations"], 3);  // --iterations overrides the scene's 4
  EXPECT_GT(s["sim"]["steps_per_second"].get<double>(), 0);
  EXPECT_EQ(s["sim"]["self_collision"], false);  // the arm's setting
  EXPECT_EQ(s["sim"]["breakdown_ms"]["self"].get<double>(), 0.0);
  EXPECT_EQ(s["sim"]["breakdown_ms"]["strain"].get<double>(), 0.0);  // no strain limit on the arm
  EXPECT_GT(s["implicit"]["queries_per_second_2_threads"].get<double>(), 0);
  EXPECT_EQ(run_leman("bench sim --vertices 20,abc").code, 2);
  const CliRun bad = run_leman("bench sim --iterations 0");
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("--iterations"), std::string::npos) << bad.out;
}
