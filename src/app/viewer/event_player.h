// Event files in the modeler: the player feeds a script's steps into the window's own input path
// (one input event per frame, so a press and its release fall on different frames; commands and
// screenshots as they come; waits), and the recorder writes a session's input as an event file.
#pragma once
#include <fstream>
#include <string>
#include <vector>

#include "app/viewer/context.h"
#include "app/viewer/events.h"

namespace leman::app {

class EventPlayer {
 public:
  EventPlayer() = default;
  /// Reads the event file at `path`. Throws Error naming the file and line of a bad step.
  explicit EventPlayer(const std::string& path);
  bool has_script() const { return !steps_.empty(); }
  /// Every step has been fed and the last wait has passed.
  bool done() const { return next_ >= steps_.size() && wait_frames_ == 0; }
  /// This frame's steps: input goes to the window's event queue, commands to the session, and a
  /// screenshot into `screenshot` (taken at the end of the frame).
  void feed(Context& c, std::string& screenshot);

 private:
  std::vector<ScriptStep> steps_;
  size_t next_ = 0;
  int wait_frames_ = 0;
};

class EventRecorder {
 public:
  EventRecorder() = default;
  /// Writes to `path` (truncated). Throws Error when it cannot.
  explicit EventRecorder(const std::string& path);
  bool on() const { return out_.is_open(); }
  /// Records `e`, seen at window frame `frame`, after a wait for the frames since the last one.
  void record(const ui::InputEvent& e, long frame);

 private:
  std::ofstream out_;
  long last_frame_ = 0;
};

}  // namespace leman::app
