// Running a batch on this machine: its shots as `leman batch task` processes, a few at once.
#pragma once
#include "app/batch/batch_folder.h"

namespace leman::app {

/// Runs every shot of the batch folder `batch` here, `jobs` at once, each with `threads` threads
/// (0: all), printing a line on stderr as a shot starts, passes each quarter of its frames and
/// ends. A failed shot does not stop the others. SIGINT / SIGTERM stop launching shots and are
/// passed to the running ones, which stop after their frame and resume when the batch runs
/// again. Returns the number of shots not done.
int run_local(const BatchRecord& batch, int jobs, int threads);

}  // namespace leman::app
