// `leman bench`: timing statistics of the hot paths, medians of several runs.
#pragma once
#include <string>

namespace leman::app {

struct BenchOptions {
  std::string what = "all";  ///< implicit, sim or all
  std::string scene;         ///< default: the bundled arm
  int repeats = 5;           ///< runs per measurement; the median is reported
  bool json = false;
};

/// Runs the benchmarks and prints a table (or JSON). Throws Error for a bad scene.
void run_bench(const BenchOptions& options);

}  // namespace leman::app
