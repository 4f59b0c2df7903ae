// Offscreen pictures of a character: skin, muscles and bones through the viewer's renderer.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "document/scene.h"
#include "rig/rig.h"

namespace leman::app {

struct RenderRequest {
  int width = 960, height = 720;
  float skin_alpha = 0.45f;  ///< translucent skin so the muscles show through; 1 = opaque
  double yaw_deg = 25, pitch_deg = 15;
  bool bones = true;    ///< draw bones and joints
  bool muscles = true;  ///< draw the muscles
  bool wireframe = false;
  /// Frame this joint (index) at `focus_radius` (m) around it instead of the whole character.
  int focus_joint = -1;
  double focus_radius = 0.1;
};

/// An offscreen context and renderer kept for a series of pictures (turntables, sequences,
/// contact sheets). Throws Error when no GL context can be made.
class Pictures {
 public:
  Pictures(int width, int height);
  ~Pictures();
  /// The character posed by `joints` with skin positions `skin`, framed on `box` (or on the skin
  /// and joints when `box` is empty): width*height*4 bytes, rows bottom-to-top.
  std::vector<unsigned char> draw(const model::Scene& scene, const model::Rig& rig, const Positions& skin,
                                  const std::vector<Iso3>& joints, const std::vector<double>& activations,
                                  const RenderRequest& req, const Box3& box = Box3());

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The box a picture of this skin and skeleton is framed on.
Box3 picture_box(const Positions& skin, const std::vector<Iso3>& joints);

/// Tiles pictures (each w x h, rows bottom-to-top) into a sheet of `columns` columns.
std::vector<unsigned char> contact_sheet(const std::vector<std::vector<unsigned char>>& tiles, int w, int h,
                                         int columns, int& sheet_w, int& sheet_h);

/// Renders the character posed by `joints` with skin positions `skin` and writes a PNG
/// atomically. Throws Error (no GL context, unwritable file).
void render_png(const model::Scene& scene, const model::Rig& rig, const Positions& skin,
                const std::vector<Iso3>& joints, const std::vector<double>& activations,
                const std::string& path, const RenderRequest& req);

}  // namespace leman::app
