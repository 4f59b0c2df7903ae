// Offscreen pictures of a character: skin, muscles and bones through the viewer's renderer.
#pragma once
#include <string>
#include <vector>

#include "model/rig.h"

namespace leman::app {

struct RenderRequest {
  int width = 960, height = 720;
  float skin_alpha = 0.45f;  ///< translucent skin so the muscles show through; 1 = opaque
  double yaw_deg = 25, pitch_deg = 15;
  bool bones = true;    ///< draw bones and joints
  bool muscles = true;  ///< draw the muscles
  bool wireframe = false;
};

/// Renders the character posed by `joints` with skin positions `skin` and writes a PNG
/// atomically. Throws Error (no GL context, unwritable file).
void render_png(const model::Scene& scene, const model::Rig& rig, const Positions& skin,
                const std::vector<Iso3>& joints, const std::vector<double>& activations,
                const std::string& path, const RenderRequest& req);

}  // namespace leman::app
