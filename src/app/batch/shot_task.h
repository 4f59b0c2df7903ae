// One shot of a batch folder, run by an array task on a cluster or by the local runner: the same
// code either way, so a shot comes out the same wherever it runs.
#pragma once
#include <string>

namespace leman::app {

/// Exit codes of run_shot_task.
enum ShotExit { kShotDone = 0, kShotFailed = 1, kShotInterrupted = 3 };

/// Runs shot `index` of the batch folder `dir`: skipped when it is done with the same settings;
/// continued with `leman bake --resume` when a signal interrupted it after a frame; otherwise its
/// scene is prepared (motion, frame range, fps, substeps, refine) into DIR/<shot>/scene.json and
/// baked from the start by `leman bake`. Its output goes to DIR/<shot>/log, its account to
/// DIR/<shot>/status.json. SIGTERM / SIGINT are passed to the bake, which stops after its frame.
/// `threads` > 0 limits the threads (the bake's --threads). Returns a ShotExit.
int run_shot_task(const std::string& dir, int index, int threads);

}  // namespace leman::app
