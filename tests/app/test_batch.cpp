// `leman batch` end to end: manifests checked as a whole, shots baked here and on a single-node
// Slurm cluster, a requeued task, a shot that fails while the others finish; every shot folder
// compared byte for byte with an ordinary `leman bake`.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <thread>

#include "core/files.h"
#include "run_process.h"

using namespace leman;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

const std::string kSource = LEMAN_SOURCE_DIR;
const std::string kArm = kSource + "/data/characters/arm.json";
const std::string kBvh = "/usr/share/assimp/models/BVH/01_01.bvh";
const std::string kClusterScript = kSource + "/tests/tools/slurm_cluster.sh";

test::ProcessRun run_leman(const std::string& args) {
  return test::run_shell(std::string(LEMAN_BINARY) + " " + args);
}

std::string fresh_dir(const std::string& name) { return test::fresh_folder("leman_batch_", name); }

bool wait_until(const std::function<bool()>& done, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!done()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return true;
}

json status_of(const std::string& dir) {
  const auto r = run_leman("batch status " + dir + " --json");
  EXPECT_EQ(r.code, 0) << r.out;
  return json::parse(r.out, nullptr, false);
}

json shot_status(const json& status, const std::string& name) {
  for (const auto& s : status["shots"])
    if (s["name"] == name) return s;
  ADD_FAILURE() << "no shot " << name << " in " << status.dump();
  return json::object();
}

// bake.json without what depends on the machine's speed.
json deterministic_fields(const std::string& bake_json) {
  json j = json::parse(read_file(bake_json));
  // Timings, and the path of the scene baked (each shot folder has its own copy).
  for (const char* k :
       {"rig_ms", "setup_ms", "total_ms", "mean_step_ms", "mean_step_breakdown_ms", "scene_file"})
    j.erase(k);
  for (auto& f : j["frames"])
    for (const char* k : {"ms", "ms_forces", "ms_solve", "ms_constraints", "ms_self", "ms_strain"}) f.erase(k);
  return j;
}

std::string frame_name(int f) {
  char name[32];
  std::snprintf(name, sizeof name, "skin_%04d.obj", f);
  return name;
}

// The same frames, byte for byte, and the same bake.json but for its timings.
void expect_same_bake(const std::string& a, const std::string& b, int frames) {
  SCOPED_TRACE(a + " vs " + b);
  for (int f = 0; f < frames; ++f) {
    ASSERT_TRUE(fs::exists(a + "/" + frame_name(f))) << a << " lacks " << frame_name(f);
    ASSERT_TRUE(fs::exists(b + "/" + frame_name(f))) << b << " lacks " << frame_name(f);
    EXPECT_EQ(read_file(a + "/" + frame_name(f)), read_file(b + "/" + frame_name(f)))
        << "frame " << f;
  }
  EXPECT_FALSE(fs::exists(a + "/" + frame_name(frames)));
  EXPECT_EQ(deterministic_fields(a + "/bake.json"), deterministic_fields(b + "/bake.json"));
}

// An ordinary `leman bake` of a shot's scene.json, as one would run it by hand (all threads).
void expect_same_as_plain_bake(const std::string& shot_dir, const std::string& ref_dir,
                               int frames) {
  const auto r = run_leman("bake " + shot_dir + "/scene.json --out " + ref_dir +
                           " --fps 24 --frames " + std::to_string(frames) + " --threads 2");
  ASSERT_EQ(r.code, 0) << r.out;
  expect_same_bake(shot_dir, ref_dir, frames);
}

// Three shots that finish (the scene's own keys; refined and cut from frame 6; motion capture
// retargeted onto the arm, from mocap frame 100 on) and one that can only fail once it runs (a
// refine far past the size limit, known only when the skin is built).
std::string write_manifest(const std::string& dir, bool with_failing_shot) {
  write_file_atomic(
      dir + "/walk_map.json",
      R"({"joints": {"RightArm": "shoulder", "RightForeArm": "elbow", "RightHand": "wrist"}, "every": 10})");
  json m = {{"leman_batch", 1},
            {"defaults",
             {{"scene", fs::relative(kArm, dir).string()}, {"frames", 10}, {"format", {"obj"}}}},
            {"shots",
             {{{"name", "plain"}},
              {{"name", "fine"}, {"refine", {{"factor", 1.5}}}, {"frames", {6, 15}}},
              {{"name", "walk"},
               {"motion", {{"bvh", kBvh}, {"map", "walk_map.json"}}},
               {"frames", {100, 109}},
               {"format", {"obj", "glb"}},
               {"compress", true}}}}};
  if (with_failing_shot)
    m["shots"].push_back({{"name", "too_fine"}, {"refine", {{"edge_length", 0.0002}}}});
  write_file_atomic(dir + "/shots.json", m.dump(2));
  return dir + "/shots.json";
}

// The single-node Slurm cluster: LEMAN_SLURM_CONF names a running one (`bash setup.sh test`
// starts it); otherwise tests/tools/slurm_cluster.sh starts one for this process and stops it at
// exit. `why` says what is missing when neither works.
struct Cluster {
  bool up = false;
  bool told = false;  ///< LEMAN_SLURM_CONF was set: the cluster must work
  std::string why, dir;

  Cluster() {
    if (const char* conf = std::getenv("LEMAN_SLURM_CONF"); conf && *conf) {
      told = true;
      ::setenv("SLURM_CONF", conf, 1);
      const auto r = test::run_shell("sinfo -h -o %T");
      up = r.code == 0 && r.out.find("idle") != std::string::npos;
      why = "LEMAN_SLURM_CONF=" + std::string(conf) + " but sinfo says: " + r.out;
      return;
    }
    dir = "/tmp/leman_batch_slurm_" + std::to_string(::getpid());
    const auto r = test::run_shell("bash " + kClusterScript + " start " + dir);
    if (r.code != 0) {
      why =
          "Slurm cannot be started here (needs root and the Debian packages slurmctld slurmd "
          "slurm-client "
          "munge; `bash setup.sh test` starts it): " +
          r.out;
      fs::remove_all(dir);
      dir.clear();
      return;
    }
    ::setenv("SLURM_CONF", (dir + "/slurm.conf").c_str(), 1);
    up = true;
  }
  ~Cluster() {
    if (dir.empty()) return;
    test::run_shell("bash " + kClusterScript + " stop " + dir);
    fs::remove_all(dir);
  }
};

Cluster& cluster() {
  static Cluster c;
  return c;
}

#define REQUIRE_SLURM()                            \
  do {                                             \
    if (!cluster().up) {                           \
      if (cluster().told) FAIL() << cluster().why; \
      GTEST_SKIP() << cluster().why;               \
    }                                              \
  } while (0)

// Waits (bounded) until squeue no longer lists the job.
bool wait_for_job(const std::string& job, double seconds) {
  return wait_until(
      [&] {
        return test::run_shell("squeue -h -j " + job).out.find_first_not_of(" \n") ==
               std::string::npos;
      },
      seconds);
}

std::string submitted_job(const test::ProcessRun& r) {
  // stdout is the job id alone on its line; stderr says what was submitted.
  std::string job;
  for (size_t start = 0; start < r.out.size();) {
    const size_t nl = std::min(r.out.find('\n', start), r.out.size());
    const std::string line = r.out.substr(start, nl - start);
    if (!line.empty() && line.find_first_not_of("0123456789") == std::string::npos) job = line;
    start = nl + 1;
  }
  return job;
}

}  // namespace

// Broken manifests: one error per broken shot naming the file, the shot and the key, and nothing
// written or submitted.
TEST(Batch, BrokenManifestNamesTheShotBeforeAnythingRuns) {
  const std::string d = fresh_dir("broken");
  write_file_atomic(d + "/knee_map.json", R"({"joints": {"RightArm": "knee"}})");
  const json good = {{"name", "good"}, {"scene", kArm}, {"frames", 3}};
  const json bad_map = {
      {"name", "walk"}, {"scene", kArm}, {"motion", {{"bvh", kBvh}, {"map", "knee_map.json"}}}};
  const json bad_refine = {{"name", "fine"}, {"scene", kArm}, {"refine", {{"factor", 100}}}};
  const json missing_scene = {{"name", "lost"}, {"scene", "no_such_scene.json"}};
  write_file_atomic(d + "/m.json",
                    json({{"leman_batch", 1}, {"shots", {good, bad_map, missing_scene}}}).dump());
  const std::string out = d + "/out";
  for (const char* mode : {"--local 2", "--slurm"}) {
    const auto r = run_leman("batch " + d + "/m.json --out " + out + " " + mode);
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(
        r.out.find(d + "/m.json: shot 'walk': motion.map: retarget: the scene has no joint 'knee'"),
        std::string::npos)
        << r.out;
    EXPECT_NE(r.out.find("shot 'lost': scene: "), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("no_such_scene.json"), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("shot 'good'"), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(out)) << "a broken manifest wrote " << out;
  }
  // Key checks name the shot and the JSON path.
  const std::vector<std::pair<json, std::string>> cases = {
      {{{"leman_batch", 1}, {"shots", {good, bad_refine}}},
       "shot 'fine': shots[1].refine.factor: expected a factor within [1, 64], got 100"},
      {{{"leman_batch", 1},
        {"shots", {good, {{"name", "r"}, {"scene", kArm}, {"frames", {5, 2}}}}}},
       "shot 'r': shots[1].frames: expected a frame count or a range"},
      {{{"leman_batch", 1},
        {"shots", {good, {{"name", "f"}, {"scene", kArm}, {"format", {"glb"}}}}}},
       "shot 'f': shots[1].format: a batch bake writes its frames"},
      {{{"leman_batch", 1},
        {"defaults", {{"compress", true}}},
        {"shots", {{{"name", "c"}, {"scene", kArm}, {"format", {"obj", "ply"}}}}}},
       "shot 'c': shots[0]: \"compress\" applies to the glb output"},
      {{{"leman_batch", 1}, {"shots", {{{"name", "c"}, {"scene", kArm}, {"compress", "yes"}}}}},
       "shot 'c': shots[0].compress: expected"},
      {{{"leman_batch", 1}, {"shots", {good, {{"name", "k"}, {"scene", kArm}, {"colour", 1}}}}},
       "shot 'k': shots[1].colour: unknown key"},
      {{{"leman_batch", 1}, {"shots", {good, good}}}, "shots[1].name: a second shot named 'good'"},
      {{{"leman_batch", 1}, {"shots", {{{"name", "a/b"}, {"scene", kArm}}}}},
       "shots[0].name: expected a shot name"},
      {{{"leman_batch", 1}, {"shots", {{{"name", "n"}}}}}, "shot 'n': shots[0]: no \"scene\""},
      {{{"leman_batch", 2}, {"shots", {good}}}, "leman_batch: expected the batch format version 1"},
      {{{"leman_batch", 1}, {"defaults", {{"substeps", 0}}}, {"shots", {good}}},
       "defaults.substeps: expected an integer within [1, 100]"},
      {{{"leman_batch", 1}, {"slurm", {{"time", "soon"}}}, {"shots", {good}}},
       "slurm.time: expected a Slurm time limit"},
  };
  for (const auto& [manifest, message] : cases) {
    write_file_atomic(d + "/case.json", manifest.dump());
    const auto r = run_leman("batch " + d + "/case.json --out " + out);
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find(d + "/case.json: " + message), std::string::npos)
        << "expected: " << message << "\ngot: " << r.out;
    EXPECT_FALSE(fs::exists(out));
  }
  // A valid manifest passes --check and still writes nothing; a bad flag is a usage error.
  write_file_atomic(d + "/ok.json", json({{"leman_batch", 1}, {"shots", {good}}}).dump());
  const auto ok = run_leman("batch " + d + "/ok.json --out " + out + " --check");
  EXPECT_EQ(ok.code, 0) << ok.out;
  EXPECT_NE(ok.out.find("1 shots, all valid"), std::string::npos) << ok.out;
  const auto bad_flag = run_leman("batch " + d + "/ok.json --out " + out + " --slurm --mem lots");
  EXPECT_EQ(bad_flag.code, 2) << bad_flag.out;
  EXPECT_NE(bad_flag.out.find("--mem: expected a memory size"), std::string::npos) << bad_flag.out;
  EXPECT_FALSE(fs::exists(out));
}

// Two shots at once here: each shot folder is what `leman bake` of its scene gives on all threads
// (the batch gives each shot one), the motion and the refine took effect, the failing shot is
// reported failed and the others done; running the batch again keeps the finished shots.
TEST(Batch, LocalShotsMatchPlainBakesAndAFailureStaysItsOwn) {
  const std::string d = fresh_dir("local");
  const std::string manifest = write_manifest(d, true);
  const std::string out = d + "/out";
  const auto r = run_leman("batch " + manifest + " --out " + out + " --local 2");
  EXPECT_EQ(r.code, 1) << r.out;  // one shot failed
  EXPECT_NE(r.out.find("[4/4] too_fine: FAILED"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("batch: 3 of 4 shots done"), std::string::npos) << r.out;
  const json st = status_of(out);
  EXPECT_EQ(st["counts"]["done"], 3) << st.dump(2);
  EXPECT_EQ(st["counts"]["failed"], 1) << st.dump(2);
  const json failed = shot_status(st, "too_fine");
  EXPECT_EQ(failed["state"], "failed");
  EXPECT_NE(failed["error"].get<std::string>().find("refine: an edge length"), std::string::npos)
      << failed.dump();
  for (const char* name : {"plain", "fine", "walk"}) {
    const json s = shot_status(st, name);
    EXPECT_EQ(s["state"], "done") << s.dump();
    EXPECT_EQ(s["frames_done"], 10) << s.dump();
    EXPECT_EQ(s["max_penetration"], 0.0) << s.dump();
    // The joint checks are the bake's own worst values over its frames.
    const json bake = json::parse(read_file(out + "/" + name + "/bake.json"));
    EXPECT_EQ(s["self_intersections"], bake["max_self_intersections"]) << s.dump();
    EXPECT_EQ(s["surface_penetration"], bake["max_surface_penetration"]) << s.dump();
    EXPECT_TRUE(s["surface_penetration"].is_number()) << s.dump();
    expect_same_as_plain_bake(out + "/" + name, d + "/plain_bake_" + name, 10);
  }
  const json plain = json::parse(read_file(out + "/plain/bake.json"));
  const json fine = json::parse(read_file(out + "/fine/bake.json"));
  EXPECT_GT(fine["vertices"].get<long>(), 2 * plain["vertices"].get<long>());
  EXPECT_NE(read_file(out + "/walk/skin_0009.obj"), read_file(out + "/plain/skin_0009.obj"));
  // "compress" reaches the bake: the walk's glb needs the quantisation extension.
  const std::string glb = read_file(out + "/walk/skin.glb");
  ASSERT_GT(glb.size(), 20u);
  EXPECT_NE(glb.substr(0, 4096).find("\"extensionsRequired\":[\"KHR_mesh_quantization\"]"), std::string::npos);
  EXPECT_FALSE(fs::exists(out + "/plain/skin.glb"));
  // The table for people says the same.
  const auto table = run_leman("batch status " + out);
  EXPECT_NE(table.out.find("3 done, 0 running, 0 queued, 1 failed"), std::string::npos)
      << table.out;
  // Again into the same folder: the done shots are kept as they are.
  const auto before = fs::last_write_time(out + "/plain/skin_0000.obj");
  const auto again = run_leman("batch " + manifest + " --out " + out + " --local 2");
  EXPECT_EQ(again.code, 1) << again.out;
  EXPECT_EQ(fs::last_write_time(out + "/plain/skin_0000.obj"), before);
  EXPECT_NE(read_file(out + "/plain/log").find("already done with these settings"),
            std::string::npos);
}

// Ctrl-C on `batch --local`: the running shots stop after their frame and are recorded as
// interrupted, the one not started stays queued, the batch exits 130 (as the shell sees it) and
// prints the command that resumes it; that command resumes the shots, which end as plain bakes.
TEST(Batch, LocalBatchStoppedByCtrlCSaysHowToResume) {
  const std::string d = fresh_dir("local_sigint");
  json shots = json::array();
  for (const char* name : {"a", "b", "c"})
    shots.push_back({{"name", name}, {"scene", kArm}, {"frames", 30}});
  write_file_atomic(d + "/m.json", json({{"leman_batch", 1}, {"shots", shots}}).dump());
  const std::string out = d + "/out";
  const std::string cmd =
      std::string(LEMAN_BINARY) + " batch " + d + "/m.json --out " + out + " --local 2";
  const auto r = test::run_shell(
      "sh -c '" + cmd + " & p=$!; n=0; while [ ! -e " + out + "/a/" + frame_name(3) +
      " ] && [ $n -lt 3600 ]; do sleep 0.05; n=$((n+1)); done; kill -INT $p; wait $p; "
      "echo status=$?'");
  EXPECT_NE(r.out.find("status=130"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("[1/3] a: interrupted (resumes when the batch runs again)"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("batch: stopping; 1 shots not started"), std::string::npos) << r.out;
  EXPECT_NE(
      r.out.find(
          "leman batch: stopped by Ctrl-C (SIGINT) with 3 of 3 shots not done; resume with: " +
          cmd + "\n"),
      std::string::npos)
      << r.out;
  const json st = status_of(out);
  for (const char* name : {"a", "b"})
    EXPECT_EQ(shot_status(st, name)["state"], "interrupted") << st.dump(2);
  EXPECT_EQ(shot_status(st, "c")["state"], "queued") << st.dump(2);
  EXPECT_LT(shot_status(st, "a")["frames_done"].get<int>(), 30) << st.dump(2);
  EXPECT_TRUE(fs::exists(out + "/a/resume.bin"));
  // The printed command finishes the batch.
  const auto again = test::run_shell(cmd);
  ASSERT_EQ(again.code, 0) << again.out;
  EXPECT_EQ(status_of(out)["counts"]["done"], 3);
  EXPECT_NE(read_file(out + "/a/log").find("resuming"), std::string::npos);
  for (const char* name : {"a", "b", "c"})
    expect_same_as_plain_bake(out + "/" + name, d + "/plain_" + name, 30);
}

// The same manifest as a Slurm array job and here with --local 2: identical shot folders, and the
// failing task does not stop the others.
TEST(Batch, SlurmShotsMatchLocalShots) {
  REQUIRE_SLURM();
  const std::string d = fresh_dir("slurm");
  const std::string manifest = write_manifest(d, true);
  const auto sub = run_leman("batch " + manifest + " --out " + d +
                             "/slurm --slurm --cpus 1 --mem 1G --throttle 3");
  ASSERT_EQ(sub.code, 0) << sub.out;
  const std::string job = submitted_job(sub);
  ASSERT_FALSE(job.empty()) << sub.out;
  const std::string script = read_file(d + "/slurm/batch.sbatch");
  for (const char* line : {"#SBATCH --array=0-3%3", "#SBATCH --requeue",
                           "#SBATCH --cpus-per-task=1", "#SBATCH --mem=1G"})
    EXPECT_NE(script.find(line), std::string::npos) << line << " missing in\n" << script;
  EXPECT_NE(script.find(std::string(LEMAN_BINARY) + "' batch task '" + d + "/slurm'"),
            std::string::npos)
      << script;
  // Meanwhile, the same batch here.
  const auto local = run_leman("batch " + manifest + " --out " + d + "/local --local 2");
  EXPECT_EQ(local.code, 1) << local.out;
  ASSERT_TRUE(wait_for_job(job, 300)) << "the Slurm job " << job << " did not finish within 300 s";
  const json st = status_of(d + "/slurm");
  EXPECT_EQ(st["mode"], "slurm");
  EXPECT_EQ(st["job_id"], job);
  EXPECT_EQ(st["counts"]["done"], 3) << st.dump(2);
  EXPECT_EQ(st["counts"]["failed"], 1) << st.dump(2);
  EXPECT_EQ(shot_status(st, "too_fine")["state"], "failed");
  for (const char* name : {"plain", "fine", "walk"}) {
    const json s = shot_status(st, name);
    EXPECT_EQ(s["state"], "done") << s.dump();
    EXPECT_EQ(s["job"].get<std::string>().rfind(job + "_", 0), 0u) << s.dump();
    expect_same_bake(d + "/slurm/" + name, d + "/local/" + name, 10);
    EXPECT_EQ(read_file(d + "/slurm/" + std::string(name) + "/scene.json"),
              read_file(d + "/local/" + std::string(name) + "/scene.json"));
  }
  EXPECT_EQ(read_file(d + "/slurm/fine/scene.skin.ply"),
            read_file(d + "/local/fine/scene.skin.ply"));
  // The files alone tell the same story as the scheduler.
  const auto files_only = run_leman("batch status " + d + "/slurm --json --no-scheduler");
  const json fo = json::parse(files_only.out, nullptr, false);
  EXPECT_EQ(fo["counts"]["done"], 3) << files_only.out;
  EXPECT_EQ(fo["asked_scheduler"], false);
}

// A task requeued mid-shot (`scontrol requeue`) stops after its frame, runs again with --resume,
// and ends with the frames of an uninterrupted bake.
TEST(Batch, RequeuedTaskFinishesIdentical) {
  REQUIRE_SLURM();
  const std::string d = fresh_dir("requeue");
  write_file_atomic(
      d + "/long.json",
      json({{"leman_batch", 1},
            {"shots", {{{"name", "long"}, {"scene", kArm}, {"frames", 48}, {"substeps", 16}}}}})
          .dump());
  const std::string out = d + "/out";
  const auto sub = run_leman("batch " + d + "/long.json --out " + out + " --slurm --cpus 2");
  ASSERT_EQ(sub.code, 0) << sub.out;
  const std::string job = submitted_job(sub);
  ASSERT_FALSE(job.empty()) << sub.out;
  ASSERT_TRUE(wait_until([&] { return fs::exists(out + "/long/" + frame_name(5)); }, 180))
      << "the task did not bake 5 frames within 180 s";
  ASSERT_FALSE(fs::exists(out + "/long/" + frame_name(47)))
      << "the shot finished before it could be requeued";
  const auto rq = test::run_shell("scontrol requeue " + job + "_0");
  ASSERT_EQ(rq.code, 0) << rq.out;
  // The task records the interruption once its bake has stopped after a frame.
  ASSERT_TRUE(wait_until(
      [&] {
        return read_file(out + "/long/status.json").find("\"interrupted\"") != std::string::npos;
      },
      60))
      << read_file(out + "/long/status.json");
  // Slurm shows the old task COMPLETING a while, then the requeued one pending.
  json mid;
  EXPECT_TRUE(wait_until(
      [&] {
        mid = status_of(out);
        return mid["shots"][0]["state"] == "queued";
      },
      60))
      << mid.dump(2);
  EXPECT_TRUE(fs::exists(out + "/long/resume.bin"));
  EXPECT_LT(mid["shots"][0]["frames_done"].get<int>(), 48);
  // Slurm holds a requeued job for a while before it may start again; let it start now. A start
  // before the old task is wholly gone from the node is refused, hence the pause.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  ASSERT_EQ(test::run_shell("scontrol update JobId=" + job + "_0 StartTime=now").code, 0);
  ASSERT_TRUE(wait_for_job(job, 180)) << "the requeued task did not finish within 180 s";
  const json st = status_of(out);
  const json s = st["shots"][0];
  EXPECT_EQ(s["state"], "done") << st.dump(2);
  EXPECT_EQ(s["attempts"], 2) << st.dump(2);
  EXPECT_NE(read_file(out + "/long/log").find("resuming"), std::string::npos);
  EXPECT_FALSE(fs::exists(out + "/long/resume.bin"));
  expect_same_as_plain_bake(out + "/long", d + "/uninterrupted", 48);
}
