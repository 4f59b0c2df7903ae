// What the modeler's window shows and how, apart from the document: the selection, the camera,
// the clock, the layers shown and the dialogs asked for. Tools and panels change it freely; only
// commands change the document.
#pragma once
#include <array>
#include <optional>
#include <string>

#include "document/scene.h"
#include "ui/camera.h"

namespace leman::app {

enum class Selection { none, joint, muscle, skin };

/// The View menu's layers (a hidden layer is not picked either).
struct Layers {
  bool skin = true, muscles = true, bones = true, wireframe = false;
  bool anchors = false, fat = false;
  float skin_alpha = 0.55f, muscle_alpha = 1.0f;
};

/// Dialogs a key, a menu or a message asked to open this frame.
struct Dialogs {
  bool open = false, export_glb = false, save_as = false, recovery = false, quit = false;
  std::string open_request;  ///< a recent file chosen from the menu
};

/// The sculpt mode's brush (S toggles the mode; the muscle panel sets the rest).
struct SculptBrush {
  bool on = false;  ///< a left drag on the selected muscle is a stroke
  std::string brush = "draw";
  double radius = 0.02;  ///< m; [ and ] change it
  double strength = 0.5;
  std::string falloff = "smooth";
  bool x = false, y = false, z = false, mirror = false;  ///< symmetry
  /// The last surface point a stroke reached (world; the panel names it).
  std::optional<Vec3> last;
};

/// The skin paint mode's brush (B toggles the mode; the Properties panel sets the rest).
struct PaintBrush {
  bool on = false;              ///< a left drag on the skin is a paint stroke
  std::string target = "fat";   ///< "fat" (paint_fat) or "tissue" (paint_tissue)
  std::string mode = "add";     ///< add, subtract or smooth; Shift swaps add and subtract
  double radius = 0.03;         ///< m; [ and ] change it
  double fat = 0.003;           ///< m, the fat a stroke adds or takes away where its weight is 1
  double tissue = 1e5;          ///< N/m per m^2, likewise for the tissue stiffness
  double smooth = 0.5;          ///< blend of a smoothing stroke
  std::string falloff = "smooth";
  bool x = false, y = false, z = false;  ///< mirror planes of the rest-pose world
  /// The last stroke's first point (rest pose; the panel names it).
  std::optional<Vec3> last;
};

struct ViewState {
  Selection selection = Selection::none;
  int joint = -1;   ///< selected joint (also the link of a selected muscle)
  int muscle = -1;  ///< selected muscle
  long vertex = 0;  ///< selected skin vertex
  ui::Camera camera;
  double time = 0;  ///< the timeline's time (s)
  bool playing = false;
  bool use_animation = false;  ///< show the animation at `time` instead of the document's posture
  bool simulate = true;
  Layers show;
  Dialogs dialogs;
  /// The posture a tool shows while it drags (inverse kinematics, a joint's ring) instead of the
  /// document's; what its release commits.
  std::optional<model::Pose> preview_pose;
  /// The last picked skin point (world), where the muscle brushes act.
  std::optional<Vec3> brush_point;
  SculptBrush sculpt;
  PaintBrush paint;
  long frame = 0;  ///< frames drawn so far
  /// The intervals between the last frames' starts (s), a ring: what the frame rate is now.
  std::array<double, 60> frame_intervals{};
  long intervals = 0;  ///< intervals recorded so far (the ring holds the last 60)
  /// Records the interval (s) between the previous frame's start and this one's.
  void add_frame_interval(double seconds) {
    frame_intervals[size_t(intervals++ % long(frame_intervals.size()))] = seconds;
  }

  /// Forgets a selected joint or muscle the scene no longer has.
  void clamp_selection(const model::Scene& s) {
    if (joint >= int(s.skeleton.joints.size())) joint = -1;
    if (muscle >= int(s.muscles.size())) muscle = -1;
  }
};

}  // namespace leman::app
