// `leman batch status`: what each shot of a batch folder is doing, from the files the tasks
// write (so it works anywhere the folder is visible), and from squeue / sacct when they are here.
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "app/batch/batch_folder.h"

namespace leman::app {

struct ShotStatus {
  std::string name;
  std::string state;  ///< queued, running, done, failed or interrupted (resumes when run again)
  std::string note;   ///< why, when the files alone do not say (e.g. "requeued")
  int frames_done = 0, frames = 0;
  double seconds = 0;  ///< wall time over its attempts so far
  int attempts = 0;
  std::string host, job;  ///< where the last attempt ran, its Slurm task
  std::string scheduler;  ///< the task's state in squeue or sacct, when asked
  std::string error;      ///< the last error line of a failed shot
  /// From the shot's bake.json: max_penetration and, where the bake records them, the joint
  /// checks self_intersections and surface_penetration (null when absent).
  nlohmann::json max_penetration, self_intersections, surface_penetration;
};

struct BatchStatus {
  BatchRecord batch;
  bool asked_scheduler = false;  ///< squeue answered
  std::vector<ShotStatus> shots;
  int count(const std::string& state) const;
};

/// The state of every shot of the batch folder `dir`; squeue / sacct are asked when
/// `ask_scheduler` and the batch went to Slurm. Throws Error when `dir` is not a batch folder.
BatchStatus batch_status(const std::string& dir, bool ask_scheduler);

/// The status as JSON (for machines).
std::string status_json(const BatchStatus& status);
/// The status as a table (for people).
std::string status_table(const BatchStatus& status);

}  // namespace leman::app
