// `leman plot`: a picture of a bake's per-frame statistics (penetration, fat violation, step
// time), drawn in software into a PNG.
#pragma once
#include <string>

namespace leman::app {

/// Reads DIR/bake.json and writes the plot to `png` (width x height pixels). Throws Error naming
/// the file and what is missing.
void plot_bake(const std::string& dir, const std::string& png, int width = 960, int height = 720);

}  // namespace leman::app
