#include "app/batch/slurm.h"

#include <cctype>

#include "app/batch/process.h"
#include "core/error.h"
#include "core/files.h"

namespace leman::app {
namespace {

// Single quotes for the shell; paths are checked to hold no quote.
std::string quoted(const std::string& s) { return "'" + s + "'"; }

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  return s.substr(a, s.find_last_not_of(" \t\r\n") - a + 1);
}

// "<index>|<state>" lines into a map (lines that do not parse are skipped).
std::map<int, std::string> index_states(const std::string& text, const std::string& job_id,
                                        bool job_ids) {
  std::map<int, std::string> out;
  size_t start = 0;
  while (start < text.size()) {
    const size_t nl = std::min(text.find('\n', start), text.size());
    const std::string line = trim(text.substr(start, nl - start));
    start = nl + 1;
    const size_t bar = line.find('|');
    if (bar == std::string::npos) continue;
    std::string key = line.substr(0, bar);
    std::string state = line.substr(bar + 1);
    if (job_ids) {  // sacct: "<job>_<index>"
      const std::string prefix = job_id + "_";
      if (key.compare(0, prefix.size(), prefix) != 0) continue;
      key = key.substr(prefix.size());
    }
    if (key.empty() || key.find_first_not_of("0123456789") != std::string::npos) continue;
    state = state.substr(0, state.find(' '));  // "CANCELLED by 0"
    out[std::stoi(key)] = state;
  }
  return out;
}

}  // namespace

std::string sbatch_script(const BatchRecord& batch, const SlurmOptions& o,
                          const std::string& job_name) {
  for (const std::string* p : {&batch.dir, &batch.leman})
    check(p->find_first_of("'\"\\ \t\n$`%") == std::string::npos,
          "batch --slurm: the path '" + *p +
              "' holds a space, a quote or a '%'; Slurm's scripts cannot name it safely");
  const int n = int(batch.shots.size());
  std::string array = "0-" + std::to_string(n - 1);
  if (o.throttle > 0) array += "%" + std::to_string(o.throttle);
  std::string s = "#!/bin/bash\n";
  s += "# A LEMAN batch: one array task per shot of " + join_path(batch.dir, "manifest.json") +
       ".\n";
  s +=
      "# Written by `leman batch --slurm`; each task is `leman batch task DIR --index N`. Submit\n";
  s += "# the batch with `leman batch MANIFEST --out DIR --slurm`: finished shots are skipped.\n";
  s += "#SBATCH --job-name=" + job_name + "\n";
  s += "#SBATCH --array=" + array + "\n";
  s += "#SBATCH --requeue\n";
  s += "#SBATCH --open-mode=append\n";
  s += "#SBATCH --output=" + join_path(batch.dir, "slurm/%A_%a.out") + "\n";
  s += "#SBATCH --chdir=" + batch.dir + "\n";
  if (!o.partition.empty()) s += "#SBATCH --partition=" + o.partition + "\n";
  if (!o.time.empty()) s += "#SBATCH --time=" + o.time + "\n";
  s +=
      "#SBATCH --cpus-per-task=" + std::to_string(o.cpus_per_task > 0 ? o.cpus_per_task : 1) + "\n";
  if (!o.mem_per_task.empty()) s += "#SBATCH --mem=" + o.mem_per_task + "\n";
  for (const auto& extra : o.sbatch_options) s += "#SBATCH " + extra + "\n";
  s += "exec " + quoted(batch.leman) + " batch task " + quoted(batch.dir) +
       " --index \"$SLURM_ARRAY_TASK_ID\" --threads \"${SLURM_CPUS_PER_TASK:-1}\"\n";
  return s;
}

std::string submit_sbatch(const std::string& script_path) {
  check(on_path("sbatch"), "batch --slurm: sbatch is not on PATH (is this a Slurm submit host?)");
  const Captured c = run_capture({"sbatch", "--parsable", script_path});
  const std::string out = trim(c.out);
  check(c.code == 0, "batch --slurm: sbatch refused " + script_path + ": " + out);
  // --parsable prints "<job id>" or "<job id>;<cluster>", after any warnings.
  std::string last =
      out.substr(out.find_last_of('\n') == std::string::npos ? 0 : out.find_last_of('\n') + 1);
  last = last.substr(0, last.find(';'));
  check(!last.empty() && last.find_first_not_of("0123456789") == std::string::npos,
        "batch --slurm: sbatch did not print a job id: " + out);
  return last;
}

SchedulerView ask_scheduler(const std::string& job_id) {
  SchedulerView v;
  if (job_id.empty() || !on_path("squeue")) return v;
  const Captured q = run_capture({"squeue", "-h", "-r", "-j", job_id, "-o", "%K|%T"});
  if (q.code == 0) {
    v.answered = true;
    v.queue = index_states(q.out, job_id, false);
  } else if (q.out.find("Invalid job id") != std::string::npos) {
    v.answered = true;  // the job ended long enough ago for the controller to forget it
  }
  if (v.answered && on_path("sacct")) {
    const Captured a = run_capture({"sacct", "-n", "-P", "-X", "-j", job_id, "-o", "JobID,State"});
    if (a.code == 0) v.accounts = index_states(a.out, job_id, true);
  }
  return v;
}

}  // namespace leman::app
