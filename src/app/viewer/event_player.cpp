#include "app/viewer/event_player.h"

#include "core/error.h"
#include "core/files.h"

namespace leman::app {

EventPlayer::EventPlayer(const std::string& path) : steps_(parse_events(read_file(path), path)) {}

void EventPlayer::feed(Context& c, std::string& screenshot) {
  if (wait_frames_ > 0) {
    --wait_frames_;
    return;
  }
  while (next_ < steps_.size()) {
    const ScriptStep& s = steps_[next_++];
    switch (s.kind) {
      case ScriptStep::Kind::wait:
        wait_frames_ = s.frames;
        return;
      case ScriptStep::Kind::command:
        c.session.command(s.command, s.origin);
        continue;
      case ScriptStep::Kind::screenshot:
        screenshot = s.path;
        return;
      case ScriptStep::Kind::input:
        c.window.events().push_back(s.input);
        return;
    }
  }
}

EventRecorder::EventRecorder(const std::string& path) {
  check_write_target(path);  // a file: never a folder, a socket or a device
  out_.open(path, std::ios::trunc);
  if (!out_) throw Error(path + ": cannot write the event recording");
}

void EventRecorder::record(const ui::InputEvent& e, long frame) {
  if (!out_.is_open()) return;
  if (frame > last_frame_) out_ << json{{"event", "wait"}, {"frames", frame - last_frame_}}.dump() << "\n";
  last_frame_ = frame;
  const std::string line = event_json(e);
  if (!line.empty()) out_ << line << "\n";
}

}  // namespace leman::app
