#include "app/batch/shot_task.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <tbb/global_control.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <thread>

#include "app/batch/batch_folder.h"
#include "app/batch/process.h"
#include "app/batch/shot_scene.h"
#include "core/error.h"
#include "core/files.h"
#include "document/refine.h"
#include "document/rig_build.h"
#include "document/scene_io.h"

namespace fs = std::filesystem;

namespace leman::app {
namespace {

bool exists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0;
}

// Whether `path` was written at or after unix time `t`.
bool written_since(const std::string& path, double t) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 &&
         double(st.st_mtim.tv_sec) + 1e-9 * double(st.st_mtim.tv_nsec) >= t - 1;
}

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v && *v ? v : fallback;
}

// "<array job>_<task>" under Slurm, "" elsewhere.
std::string slurm_task_name() {
  const std::string job = env_or("SLURM_ARRAY_JOB_ID", env_or("SLURM_JOB_ID", ""));
  if (job.empty()) return "";
  const std::string task = env_or("SLURM_ARRAY_TASK_ID", "");
  return task.empty() ? job : job + "_" + task;
}

// Sends this process's stdout and stderr to the shot's log (appended: a requeued shot keeps the
// account of every attempt).
void output_to_log(const std::string& log) {
  const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  check(fd >= 0, log + ": cannot open the shot's log");
  std::fflush(stdout);
  std::fflush(stderr);
  ::dup2(fd, 1);
  ::dup2(fd, 2);
  ::close(fd);
}

// A fresh start: what an earlier attempt or other settings left, except the log and the record.
void clear_shot_folder(const std::string& shot_dir) {
  for (const auto& e : fs::directory_iterator(shot_dir)) {
    const std::string name = e.path().filename().string();
    if (name == "log" || name == "status.json") continue;
    fs::remove_all(e.path());
  }
}

// The last line of the log that says "error" (else its last line), for the shot's record.
std::string last_error_line(const std::string& log) {
  std::string text;
  try {
    text = read_file(log);
  } catch (const Error&) {
    return "";
  }
  if (text.size() > 16384) text = text.substr(text.size() - 16384);
  std::string last, last_error;
  size_t start = 0;
  while (start < text.size()) {
    const size_t nl = std::min(text.find('\n', start), text.size());
    const std::string line = text.substr(start, nl - start);
    if (!line.empty() && line.find_first_not_of(" \r\t") != std::string::npos) {
      last = line;
      if (line.find("error") != std::string::npos) last_error = line;
    }
    start = nl + 1;
  }
  return last_error.empty() ? last : last_error;
}

bool keep_going(double, const std::string&) { return !stop_requested(); }

// The shot's scene, prepared and saved as DIR/<shot>/scene.json.
void prepare_scene(const Shot& shot, const std::string& scene_json) {
  ShotFiles files;
  model::Scene scene = shot_scene(shot, files);
  if (shot.refine) {
    const model::Rig rig = model::build_rig(scene, keep_going);
    model::RefineOptions opt;
    opt.factor = shot.refine->factor;
    opt.edge_length = shot.refine->edge_length;
    opt.loop = shot.refine->loop;
    opt.progress = keep_going;
    model::RefineReport rep;
    scene = model::refine_scene(scene, rig, opt, &rep);
    std::fprintf(stderr, "refined %ld -> %ld skin vertices (edge %.4g m) in %.2f s\n",
                 rep.vertices_before, rep.vertices_after, rep.target_edge, rep.ms / 1000);
  }
  model::save_scene(scene_json, scene);
  std::fprintf(stderr, "wrote %s\n", scene_json.c_str());
}

std::vector<std::string> bake_command(const BatchRecord& batch, const Shot& shot, int frames,
                                      double fps, const std::string& shot_dir, int threads,
                                      bool resume) {
  char fps_text[64];
  std::snprintf(fps_text, sizeof fps_text, "%.17g", fps);
  std::vector<std::string> argv{batch.leman,
                                "bake",
                                join_path(shot_dir, "scene.json"),
                                "--out",
                                shot_dir,
                                "--fps",
                                fps_text,
                                "--frames",
                                std::to_string(frames),
                                "--format",
                                shot.format_list()};
  if (shot.compress) argv.push_back("--compress");
  if (threads > 0) argv.insert(argv.end(), {"--threads", std::to_string(threads)});
  if (resume) argv.push_back("--resume");
  return argv;
}

// Runs the bake and waits, passing a stop request on once. The bake has a process group of its
// own, so a Ctrl-C on a terminal reaches it only through here: exactly one SIGTERM. Under Slurm
// the scheduler signals every process of the task itself, the bake included; the request is
// passed on only if the bake still runs `kSlurmGrace` later (a signal that reached this process
// alone, e.g. `scancel --batch`). Returns the bake's exit code.
int run_bake(const std::vector<std::string>& argv, const std::string& asset_dir) {
  constexpr double kSlurmGrace = 10;  // s; a frame takes well under that
  const std::string assets = env_or("LEMAN_ASSET_PATH", "");
  const bool slurm = !env_or("SLURM_JOB_ID", "").empty();
  // The scene's own files (an imported skin mesh) stay beside the original scene file.
  const pid_t pid = spawn(
      argv, "", {"LEMAN_ASSET_PATH=" + asset_dir + (assets.empty() ? "" : ":" + assets)}, true);
  bool passed_on = false;
  double asked = 0;
  for (;;) {
    if (const auto code = poll_child(pid)) return *code;
    if (stop_requested() && asked == 0) asked = unix_now();
    if (asked > 0 && !passed_on && (!slurm || unix_now() - asked > kSlurmGrace)) {
      ::kill(pid, SIGTERM);
      passed_on = true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

std::string command_line(const std::vector<std::string>& argv) {
  std::string out;
  for (const auto& a : argv) out += (out.empty() ? "" : " ") + a;
  return out;
}

}  // namespace

int run_shot_task(const std::string& dir_in, int index, int threads) {
  const std::string dir = absolute_path(dir_in);
  const BatchRecord batch = read_batch_record(dir);
  const Manifest manifest = read_batch_manifest(dir);
  check(manifest.shots.size() == batch.shots.size(),
        dir + ": manifest.json and batch.json list different shots");
  check(index >= 0 && size_t(index) < manifest.shots.size(),
        "batch task: no shot " + std::to_string(index) + " (the batch has " +
            std::to_string(manifest.shots.size()) + ")");
  const Shot& shot = manifest.shots[size_t(index)];
  const int frames = batch.shots[size_t(index)].frames;
  const std::string shot_dir = shot_folder(dir, shot.name);
  fs::create_directories(shot_dir);
  const std::string log = join_path(shot_dir, "log");
  std::fprintf(stderr, "leman batch: shot %s (%d of %zu): log in %s\n", shot.name.c_str(),
               index + 1, manifest.shots.size(), log.c_str());
  output_to_log(log);
  std::unique_ptr<tbb::global_control> limit;
  if (threads > 0)
    limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                  threads);

  const std::string spec = batch.shots[size_t(index)].spec;  // as submitted: what status compares
  const std::optional<ShotRecord> before = read_shot_record(shot_dir);
  const bool same = before && before->spec == spec;
  if (same && before->state == "done" && exists(join_path(shot_dir, "bake.json"))) {
    std::fprintf(stderr, "shot %s: already done with these settings\n", shot.name.c_str());
    return kShotDone;
  }
  ShotRecord r;
  r.attempts = (same ? before->attempts : 0) + 1;
  r.seconds = same ? before->seconds : 0;
  r.state = "running";
  r.host = host_name();
  r.pid = long(::getpid());
  r.job = slurm_task_name();
  r.started = unix_now();
  r.spec = spec;
  const std::string scene_json = join_path(shot_dir, "scene.json");
  r.resumed = same && exists(join_path(shot_dir, "resume.bin")) && exists(scene_json);
  write_shot_record(shot_dir, r);
  std::fprintf(stderr, "=== shot %s, attempt %d on %s%s%s, %s ===\n", shot.name.c_str(), r.attempts,
               r.host.c_str(), r.job.empty() ? "" : ", job ", r.job.c_str(),
               r.resumed ? "resuming" : "from the start");

  auto finish = [&](const char* state, int code, const std::string& error) {
    r.state = state;
    r.exit_code = code;
    r.error = error;
    r.finished = unix_now();
    r.seconds += r.finished - r.started;
    write_shot_record(shot_dir, r);
    std::fprintf(stderr, "=== shot %s: %s%s%s ===\n", shot.name.c_str(), state,
                 error.empty() ? "" : ": ", error.c_str());
  };
  try {
    if (!r.resumed) {
      clear_shot_folder(shot_dir);
      prepare_scene(shot, scene_json);
    }
  } catch (const Cancelled&) {
    finish("interrupted", kShotInterrupted, "");
    return kShotInterrupted;
  } catch (const Error& e) {
    std::fprintf(stderr, "leman batch task: error: %s\n", e.what());
    finish(stop_requested() ? "interrupted" : "failed", kShotFailed, e.what());
    return stop_requested() ? kShotInterrupted : kShotFailed;
  }
  const auto argv = bake_command(batch, shot, frames, batch.shots[size_t(index)].fps, shot_dir,
                                 threads, r.resumed);
  std::fprintf(stderr, "running: %s\n", command_line(argv).c_str());
  std::fflush(stderr);
  const int code = run_bake(argv, parent_dir(shot.scene));
  if (code == 0) {
    finish("done", 0, "");
    return kShotDone;
  }
  // Stopped by a signal: Slurm requeueing or preempting the task, Ctrl-C here, or the bake alone
  // (which then ends by that signal: 128 + SIGINT or SIGTERM).
  if (stop_requested() || code == 128 + SIGINT || code == 128 + SIGTERM ||
      written_since(join_path(shot_dir, "resume.bin"), r.started)) {
    finish("interrupted", code, "");
    return kShotInterrupted;
  }
  finish("failed", code, last_error_line(log));
  return kShotFailed;
}

}  // namespace leman::app
