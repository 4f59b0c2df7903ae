// What the modeler's parts share: the session (the document), the stage (what it builds), the
// view state and the window. Tools, panels, the event player and the socket all act through it,
// so each of them sees the same posture, the same rays and the same command path.
#pragma once
#include <nlohmann/json.hpp>
#include <vector>

#include "app/viewer/session.h"
#include "app/viewer/stage.h"
#include "app/viewer/view_state.h"
#include "ui/window.h"

namespace leman::app {

using json = nlohmann::json;

class Context {
 public:
  Context(Session& session, Stage& stage, ViewState& view, ui::Window& window, const ui::InputState& input)
      : session(session), stage(stage), view(view), window(window), input(input) {}

  Session& session;
  Stage& stage;
  ViewState& view;
  ui::Window& window;
  const ui::InputState& input;
  /// A command a panel asked for while it was drawn, run once the panels are done (so it does
  /// not change the document under a panel still reading it).
  json deferred;

  const model::Scene& scene() const { return session.scene(); }
  /// The posture shown: a tool's preview, the animation at the timeline's time, or the
  /// document's own posture.
  model::Pose pose() const;
  /// World transforms of the joints at that posture.
  std::vector<Iso3> joints() const { return scene().skeleton.forward(pose()); }
  /// Muscle activations at the timeline's time.
  std::vector<double> activations() const { return scene().activations_at(view.time); }

  /// The window's framebuffer size in pixels.
  void size(int& width, int& height) const;
  /// The camera's viewing direction (unit).
  Vec3 view_dir() const;
  /// The unit ray through mouse pixel (mx, my).
  Vec3 ray(double mx, double my) const;
  /// The point under mouse pixel (mx, my) at `depth` along the viewing direction.
  Vec3 point_at_depth(double mx, double my, double depth) const;

  /// Applies a command from the window (origin "view"); false when it failed (logged).
  bool command(const json& j) { return session.command(j.dump(), "view"); }
  void log(const std::string& line) { session.log(line); }
};

}  // namespace leman::app
