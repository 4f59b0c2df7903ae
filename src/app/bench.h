// `leman bench`: timing statistics of the hot paths, medians of several runs.
#pragma once
#include <optional>
#include <string>
#include <vector>

namespace leman::app {

struct BenchOptions {
  std::string what = "all";  ///< implicit, sim, sculpt or all (implicit and sim)
  std::string scene;         ///< default: the bundled arm
  int repeats = 5;           ///< runs per measurement; the median is reported
  bool json = false;
  /// Skin sizes to measure at: the scene's skin is re-meshed to about each count (refine), and
  /// every benchmark runs on each. Empty: the skin as the scene makes it.
  std::vector<long> vertices;
  double dt = 1.0 / 60;      ///< time step of the sim benchmark (s)
  /// Projective-dynamics iterations per step of the sim benchmark; 0: the scene's own setting.
  int iterations = 0;
  std::string muscle = "biceps";  ///< the muscle the sculpt benchmark strokes
  /// Skin self-collision in the sim benchmark, on or off; unset: the scene's setting (its
  /// simulation.self_thickness either way).
  std::optional<bool> self_collision;
};

/// Runs the benchmarks and prints a table (or JSON). Throws Error for a bad scene.
void run_bench(const BenchOptions& options);

}  // namespace leman::app
