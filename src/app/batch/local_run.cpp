#include "app/batch/local_run.h"

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

#include "app/batch/process.h"
#include "app/batch/shot_task.h"
#include "app/batch/status.h"
#include "core/files.h"

namespace leman::app {
namespace {

struct Running {
  pid_t pid = -1;
  int quarter = 0;  ///< quarters of its frames reported so far
  double started = 0;
};

// The line printed when shot i ends, from its status.json (the task's own account).
void report_end(const BatchRecord& batch, size_t i, int code, const char* tag) {
  const BatchShot& b = batch.shots[i];
  const std::string dir = shot_folder(batch.dir, b.name);
  std::optional<ShotRecord> r = read_shot_record(dir);
  if (code >= 128 && (!r || r->state == "running")) {
    // Killed before it could write its record (out of memory, SIGKILL): record it here.
    ShotRecord dead = r ? *r : ShotRecord{};
    dead.state = "failed";
    dead.exit_code = code;
    dead.error = "the task was killed by signal " + std::to_string(code - 128);
    dead.finished = unix_now();
    dead.seconds += dead.started > 0 ? dead.finished - dead.started : 0;
    write_shot_record(dir, dead);
    r = dead;
  }
  const std::string state = r ? r->state : "failed";
  if (state == "done") {
    const BatchStatus st = batch_status(batch.dir, false);
    const ShotStatus& s = st.shots[i];
    std::fprintf(stderr, "%s %s: done, %d frames in %.1f s, max penetration %.3g m\n", tag,
                 b.name.c_str(), s.frames_done, s.seconds,
                 s.max_penetration.is_number() ? s.max_penetration.get<double>() : -1.0);
  } else if (state == "interrupted") {
    std::fprintf(stderr, "%s %s: interrupted (resumes when the batch runs again)\n", tag,
                 b.name.c_str());
  } else {
    std::fprintf(stderr, "%s %s: FAILED (exit %d): %s\n    log: %s\n", tag, b.name.c_str(),
                 r ? r->exit_code : code, r ? r->error.c_str() : "no status.json was written",
                 join_path(dir, "log").c_str());
  }
}

}  // namespace

int run_local(const BatchRecord& batch, int jobs, int threads) {
  const std::string self = batch.leman;
  const size_t n = batch.shots.size();
  std::map<size_t, Running> running;
  size_t next = 0;
  int not_done = 0;
  bool passed_on = false;
  auto tag = [&](size_t i) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "[%zu/%zu]", i + 1, n);
    return std::string(buf);
  };
  while (next < n || !running.empty()) {
    while (!stop_requested() && next < n && int(running.size()) < jobs) {
      const size_t i = next++;
      const std::string dir = shot_folder(batch.dir, batch.shots[i].name);
      std::filesystem::create_directories(dir);
      std::vector<std::string> argv{self, "batch", "task", batch.dir, "--index", std::to_string(i)};
      if (threads > 0) argv.insert(argv.end(), {"--threads", std::to_string(threads)});
      running[i] = {spawn(argv, join_path(dir, "log")), 0, unix_now()};
      std::fprintf(stderr, "%s %s: started (%d frames)\n", tag(i).c_str(),
                   batch.shots[i].name.c_str(), batch.shots[i].frames);
    }
    if (stop_requested() && !passed_on) {
      for (const auto& [i, r] : running) ::kill(r.pid, SIGTERM);
      passed_on = true;
      if (next < n) std::fprintf(stderr, "batch: stopping; %zu shots not started\n", n - next);
      not_done += int(n - next);
      next = n;
    }
    for (auto it = running.begin(); it != running.end();) {
      const size_t i = it->first;
      if (const auto code = poll_child(it->second.pid)) {
        report_end(batch, i, *code, tag(i).c_str());
        const auto r = read_shot_record(shot_folder(batch.dir, batch.shots[i].name));
        not_done += !(r && r->state == "done");
        it = running.erase(it);
        continue;
      }
      const int total = batch.shots[i].frames;
      const int done = frames_on_disk(shot_folder(batch.dir, batch.shots[i].name), total);
      const int quarter = total > 0 ? 4 * done / total : 0;
      if (quarter > it->second.quarter && quarter < 4) {
        std::fprintf(stderr, "%s %s: %d/%d frames (%.0f s)\n", tag(i).c_str(),
                     batch.shots[i].name.c_str(), done, total, unix_now() - it->second.started);
        it->second.quarter = quarter;
      }
      ++it;
    }
    if (!running.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return not_done;
}

}  // namespace leman::app
