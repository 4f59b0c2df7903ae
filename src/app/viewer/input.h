// The window's input, real or replayed, on one path: ImGui sees every event; keys not taken by
// a text field are shortcuts; the wheel zooms; a press in the view goes to the first tool that
// takes it, which then owns the drag until the release.
#pragma once
#include <memory>
#include <vector>

#include "app/viewer/context.h"
#include "app/viewer/event_player.h"
#include "app/viewer/tools/tool.h"

namespace leman::app {

class Input {
 public:
  Input() : tools_(make_tools()) {}
  /// Takes every queued window event: recorded when `recorder` is on, applied to the input
  /// state, given to ImGui, and dispatched.
  void process(Context& c, ui::InputState& state, EventRecorder& recorder);
  /// Wheel movement this frame (for ImGui).
  double wheel() const { return wheel_; }
  const std::vector<std::unique_ptr<Tool>>& tools() const { return tools_; }
  /// The tool that owns the current drag, or null.
  const Tool* active() const { return active_; }

 private:
  void handle(Context& c, const ui::InputEvent& e, const ui::InputState& before);
  void shortcut(Context& c, const ui::InputEvent& e);
  std::vector<std::unique_ptr<Tool>> tools_;
  Tool* active_ = nullptr;
  double wheel_ = 0;
};

}  // namespace leman::app
