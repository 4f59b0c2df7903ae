// `leman soak`: a long bake of random key postures, to show that memory stays flat and every
// frame stays within the penetration bar over thousands of frames.
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>

#include "core/progress.h"
#include "document/scene.h"

namespace leman::app {

struct SoakOptions {
  int frames = 3000;
  uint64_t seed = 1;
  double key_every = 0.5;  ///< seconds between random key postures
  ProgressFn progress;
};

/// The scene's animation replaced by random key postures (every DOF uniform within its limits,
/// random ease), one every `key_every` seconds over `duration`; deterministic for a seed.
model::Animation random_keys(const model::Skeleton& skeleton, double duration, double key_every,
                             uint64_t seed);

/// Bakes `options.frames` frames of random postures (nothing written) and reports penetration,
/// the frame times and the resident memory sampled through the run. Throws Error; Cancelled
/// when progress asks to stop.
nlohmann::ordered_json run_soak(const model::Scene& scene, const SoakOptions& options);

}  // namespace leman::app
