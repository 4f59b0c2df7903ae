#include "app/batch/status.h"

#include <sys/stat.h>

#include <cerrno>
#include <csignal>
#include <cstdio>

#include "app/batch/process.h"
#include "app/batch/slurm.h"
#include "core/error.h"
#include "core/files.h"

namespace leman::app {
namespace {

bool exists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0;
}

// A task that recorded itself running on this host and whose process is gone ended without a word.
bool gone_from_here(const ShotRecord& r) {
  return r.host == host_name() && r.pid > 0 && ::kill(pid_t(r.pid), 0) != 0 && errno == ESRCH;
}

void read_bake(ShotStatus& s, const std::string& shot_dir) {
  const std::string path = join_path(shot_dir, "bake.json");
  if (!exists(path)) return;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_file(path));
  } catch (const std::exception&) {
    return;
  }
  if (!j.is_object()) return;
  if (j.contains("max_penetration")) s.max_penetration = j["max_penetration"];
  // The joint checks, worst over the frames (bake.json's per-frame values are under "frames").
  if (j.contains("max_self_intersections")) s.self_intersections = j["max_self_intersections"];
  if (j.contains("max_surface_penetration")) s.surface_penetration = j["max_surface_penetration"];
  if (s.state == "done" && j.contains("frame_count") && j["frame_count"].is_number_integer())
    s.frames_done = j["frame_count"].get<int>();
}

bool queued_state(const std::string& q) {
  return q == "PENDING" || q == "REQUEUED" || q == "REQUEUE_HOLD" || q == "REQUEUE_FED" ||
         q == "SUSPENDED" || q == "RESV_DEL_HOLD";
}

ShotStatus shot_status(const BatchRecord& batch, size_t i, const SchedulerView& view) {
  const BatchShot& b = batch.shots[i];
  ShotStatus s;
  s.name = b.name;
  s.frames = b.frames;
  const std::string dir = shot_folder(batch.dir, b.name);
  std::optional<ShotRecord> r = read_shot_record(dir);
  if (r && r->spec != b.spec) r.reset();  // from a batch with other settings
  const auto q = view.queue.find(int(i));
  const auto a = view.accounts.find(int(i));
  if (q != view.queue.end())
    s.scheduler = q->second;
  else if (a != view.accounts.end())
    s.scheduler = a->second;
  if (r) {
    s.attempts = r->attempts;
    s.host = r->host;
    s.job = r->job;
    s.seconds = r->seconds + (r->state == "running" ? unix_now() - r->started : 0.0);
    s.state = r->state;
    s.error = r->error;
  }
  if (q != view.queue.end() && queued_state(q->second)) {
    s.state = "queued";
    if (r)
      s.note = r->state == "done" ? "queued again"
                                  : "requeued after attempt " + std::to_string(r->attempts);
  } else if (q != view.queue.end() && q->second == "COMPLETING" && r && r->state != "running") {
    // The task is being cleaned up after its own last word (done, failed, or interrupted and
    // about to be requeued): that word is the shot's state until the scheduler moves on.
  } else if (q != view.queue.end()) {
    s.state = "running";
  } else if (!r) {
    s.state = "queued";
    if (view.answered) {
      // Neither in the queue nor started: sacct may know why (cancelled, failed to start).
      if (a != view.accounts.end() && a->second == "RUNNING") {
        s.state = "running";
      } else if (a != view.accounts.end() && a->second != "PENDING") {
        s.state = "failed";
        s.note = "never started (Slurm: " + a->second + ")";
      } else if (view.accounts.empty()) {
        s.note = "not started";
      }
    }
  } else if (r->state == "running") {
    if (gone_from_here(*r)) {
      s.state = "failed";
      s.note = "the task ended without reporting (killed?)";
    } else if (view.answered) {
      // Not in the queue: it may have finished while we asked, else it was killed.
      const auto again = read_shot_record(dir);
      if (again && again->state != "running") {
        s.state = again->state;
        s.error = again->error;
        s.seconds = again->seconds;
      } else {
        s.state = "failed";
        s.note = a != view.accounts.end() ? "Slurm: " + a->second
                                          : "no longer queued and did not report (killed?)";
      }
    }
  }
  s.frames_done = frames_on_disk(dir, b.frames);
  read_bake(s, dir);
  return s;
}

std::string number_or_dash(const nlohmann::json& v) {
  if (v.is_null()) return "-";
  if (v.is_number()) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3g", v.get<double>());
    return buf;
  }
  if (v.is_boolean() || v.is_string()) return v.dump();
  if (v.is_object()) {  // a check's summary: its numbers, "key=value"
    std::string out;
    for (auto it = v.begin(); it != v.end() && out.size() < 40; ++it)
      if (it->is_number() || it->is_boolean())
        out += (out.empty() ? "" : " ") + it.key() + "=" + number_or_dash(*it);
    return out.empty() ? "yes" : out;
  }
  return v.dump().substr(0, 40);
}

}  // namespace

int BatchStatus::count(const std::string& state) const {
  int n = 0;
  for (const auto& s : shots) n += s.state == state;
  return n;
}

BatchStatus batch_status(const std::string& dir_in, bool ask) {
  BatchStatus st;
  st.batch = read_batch_record(absolute_path(dir_in));
  SchedulerView view;
  if (ask && st.batch.mode == "slurm") view = ask_scheduler(st.batch.job_id);
  st.asked_scheduler = view.answered;
  for (size_t i = 0; i < st.batch.shots.size(); ++i)
    st.shots.push_back(shot_status(st.batch, i, view));
  return st;
}

std::string status_json(const BatchStatus& st) {
  nlohmann::ordered_json o;
  o["dir"] = st.batch.dir;
  o["mode"] = st.batch.mode;
  o["job_id"] = st.batch.job_id;
  o["asked_scheduler"] = st.asked_scheduler;
  nlohmann::ordered_json counts;
  for (const char* k : {"queued", "running", "done", "failed", "interrupted"})
    counts[k] = st.count(k);
  o["counts"] = counts;
  nlohmann::ordered_json shots = nlohmann::ordered_json::array();
  for (const auto& s : st.shots)
    shots.push_back({{"name", s.name},
                     {"state", s.state},
                     {"note", s.note},
                     {"frames_done", s.frames_done},
                     {"frames", s.frames},
                     {"seconds", s.seconds},
                     {"attempts", s.attempts},
                     {"host", s.host},
                     {"job", s.job},
                     {"scheduler", s.scheduler},
                     {"max_penetration", s.max_penetration},
                     {"self_intersections", s.self_intersections},
                     {"surface_penetration", s.surface_penetration},
                     {"error", s.error}});
  o["shots"] = shots;
  return o.dump(2) + "\n";
}

std::string status_table(const BatchStatus& st) {
  std::string out;
  char line[512];
  std::snprintf(line, sizeof line,
                "batch %s (%s%s%s, %zu shots): %d done, %d running, %d queued, %d failed",
                st.batch.dir.c_str(), st.batch.mode.c_str(), st.batch.job_id.empty() ? "" : " job ",
                st.batch.job_id.c_str(), st.shots.size(), st.count("done"), st.count("running"),
                st.count("queued"), st.count("failed"));
  out += line;
  if (st.count("interrupted"))
    out += ", " + std::to_string(st.count("interrupted")) + " interrupted";
  out += "\n";
  std::snprintf(line, sizeof line, "%-24s %-11s %13s %9s %8s %15s %18s %19s\n", "shot", "state",
                "frames", "time", "attempts", "max penetration", "self-intersections",
                "surface penetration");
  out += line;
  for (const auto& s : st.shots) {
    const std::string frames = std::to_string(s.frames_done) + "/" + std::to_string(s.frames);
    char time[32];
    std::snprintf(time, sizeof time, "%.1f s", s.seconds);
    std::snprintf(line, sizeof line, "%-24s %-11s %13s %9s %8d %15s %18s %19s\n", s.name.c_str(),
                  s.state.c_str(), frames.c_str(), time, s.attempts,
                  number_or_dash(s.max_penetration).c_str(),
                  number_or_dash(s.self_intersections).c_str(),
                  number_or_dash(s.surface_penetration).c_str());
    out += line;
    if (!s.note.empty()) out += "    " + s.note + "\n";
    if (s.state == "failed" && !s.error.empty()) out += "    " + s.error + "\n";
  }
  return out;
}

}  // namespace leman::app
