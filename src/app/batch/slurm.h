// Slurm for a batch: the array job script (one task per shot, each `leman batch task`), its
// submission with sbatch, and what squeue / sacct say about the tasks.
#pragma once
#include <map>
#include <optional>
#include <string>

#include "app/batch/batch_folder.h"
#include "app/batch/manifest.h"

namespace leman::app {

/// DIR/batch.sbatch's text: an array of one task per shot of `batch` (throttled, partition,
/// time, CPUs and memory per task from `options`), requeueable, output appended to
/// DIR/slurm/<job>_<task>.out, each task exec'ing `leman batch task DIR --index N` with the
/// task's CPU count as its thread count. Every path is absolute (shared storage).
std::string sbatch_script(const BatchRecord& batch, const SlurmOptions& options,
                          const std::string& job_name);

/// Submits `script_path` with sbatch and returns the job id. Throws Error with sbatch's message.
std::string submit_sbatch(const std::string& script_path);

/// What the scheduler says, per array task index.
struct SchedulerView {
  bool answered = false;                ///< squeue ran and knew the job, or said it is gone
  std::map<int, std::string> queue;     ///< squeue: PENDING, RUNNING, COMPLETING, ...
  std::map<int, std::string> accounts;  ///< sacct (when accounting is on): COMPLETED, FAILED, ...
};
/// Asks squeue and sacct (when they are on PATH) about the array job `job_id`.
SchedulerView ask_scheduler(const std::string& job_id);

}  // namespace leman::app
