// Event files (`leman view --script/--record`): one JSON object per line, the window's own input
// events plus commands, waits and screenshots. See docs/viewer.md.
#pragma once
#include <string>
#include <vector>

#include "ui/window.h"

namespace leman::app {

/// One line of an event file: an input event, a command, a wait or a screenshot.
struct ScriptStep {
  enum class Kind { input, command, wait, screenshot } kind = Kind::input;
  ui::InputEvent input;
  std::string command;  ///< JSON text
  int frames = 0;
  std::string path;
  std::string origin;   ///< "file:line" for messages
};

/// Largest pointer coordinate (pixels), wheel step and typed text (bytes) an event may carry.
constexpr double kMaxPixel = 1e5;
constexpr double kMaxScroll = 100;
constexpr size_t kMaxText = 4096;

/// Parses an event file; blank lines and '#' comments are skipped. Each line is read as
/// document/json_node.h parse_json reads (depth, size and UTF-8 checked); numbers out of the
/// ranges above are refused. Throws Error naming "<name>:<line>" and the problem.
std::vector<ScriptStep> parse_events(const std::string& text, const std::string& name);

/// The event-file line for an input event ("" for keys that have no name).
std::string event_json(const ui::InputEvent& e);

}  // namespace leman::app
