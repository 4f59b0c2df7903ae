// `leman view --listen SOCKET`: the messages other processes send the live session, answered
// between frames. One handler per kind of message: "cmd" (a command), "event" (as in event
// files), "query" (state, scene, skin, project, handles), "show" (layers), "save" and "quit".
#pragma once
#include <memory>
#include <string>

#include "app/viewer/context.h"
#include "app/viewer/listen.h"

namespace leman::app {

class SocketServer {
 public:
  /// Listens at `path` (see Listener). Throws Error when it cannot.
  explicit SocketServer(const std::string& path, const ListenLimits& limits = {}) : listener_(path, limits) {}
  const std::string& path() const { return listener_.path(); }
  /// Answers every message received since the last frame. An input event goes to the window's
  /// queue; a screenshot asked for goes into `screenshot` (taken at the end of the frame).
  void serve(Context& c, std::string& screenshot);

 private:
  Listener listener_;
};

/// One message's answer (a JSON object with "ok" and, on failure, "error"). Throws Error for a
/// malformed message; the caller turns it into an error answer.
json answer_message(Context& c, const std::string& line, const std::string& origin, std::string& screenshot);

/// The reply line for a message: answer_message's answer, or {"ok": false, "error": ...} for
/// whatever it throws; valid UTF-8 always, and it never throws.
std::string reply_line(Context& c, const std::string& line, const std::string& origin, std::string& screenshot);

}  // namespace leman::app
