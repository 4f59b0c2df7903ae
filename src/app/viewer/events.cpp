// Event files: one JSON object per line, the same events the window produces.
#include "app/viewer/events.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "document/json_node.h"

namespace leman::app {
namespace {

using json = nlohmann::json;
using ui::InputEvent;

// GLFW key codes by name (letters and digits are their ASCII codes).
const std::pair<const char*, int> kKeys[] = {
    {"space", 32},       {"escape", 256},     {"enter", 257},      {"tab", 258},
    {"backspace", 259},  {"delete", 261},     {"right", 262},      {"left", 263},
    {"down", 264},       {"up", 265},         {"home", 268},       {"end", 269},
    {"left_shift", 340}, {"left_control", 341}, {"left_alt", 342}, {"left_bracket", 91},
    {"right_bracket", 93}};

int key_code(const std::string& name, const std::string& where) {
  if (name.size() == 1 && std::isalnum(static_cast<unsigned char>(name[0])))
    return std::toupper(static_cast<unsigned char>(name[0]));
  for (const auto& [n, c] : kKeys)
    if (name == n) return c;
  throw Error(where + ": unknown key '" + excerpt(name) + "' (letters, digits, space, escape, enter, tab, "
              "backspace, delete, arrows, home, end, left_shift, left_control, left_alt, left_bracket, "
              "right_bracket)");
}

std::string key_name(int code) {
  if ((code >= 'A' && code <= 'Z') || (code >= '0' && code <= '9')) return std::string(1, char(code));
  for (const auto& [n, c] : kKeys)
    if (c == code) return n;
  return "";
}

}  // namespace

std::vector<ScriptStep> parse_events(const std::string& text, const std::string& name) {
  std::vector<ScriptStep> out;
  size_t start = 0;
  int lineno = 0;
  while (start < text.size()) {
    const size_t end = std::min(text.find('\n', start), text.size());
    const std::string line = text.substr(start, end - start);
    start = end + 1;
    ++lineno;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const std::string where = name + ":" + std::to_string(lineno);
    model::JsonOptions read;
    read.one_line = true;
    const json j = model::parse_json(line, where, read);
    if (!j.is_object() || !j.contains("event") || !j["event"].is_string())
      throw Error(where + ": an event is a JSON object with an \"event\" string");
    const std::string ev = j["event"];
    // Numbers where they enter: window pixels and wheel steps a person can produce, nothing that
    // would make the camera or a pick ray non-finite.
    auto num = [&](const char* k, double limit, const char* unit) {
      if (!j.contains(k) || !j[k].is_number()) throw Error(where + ": " + excerpt(ev) + " needs a number '" + k + "'");
      const double v = j[k].get<double>();
      if (!(std::abs(v) <= limit))
        throw Error(where + ": " + excerpt(ev) + ": '" + k + "' must be within [-" + std::to_string(long(limit)) +
                    ", " + std::to_string(long(limit)) + "] " + unit + ", got " + model::json_excerpt(j[k]));
      return v;
    };
    auto flag = [&](const char* k) { return j.contains(k) && j[k].is_boolean() && j[k].get<bool>(); };
    ScriptStep s;
    s.origin = where;
    InputEvent& e = s.input;
    e.ctrl = flag("ctrl");
    e.shift = flag("shift");
    e.alt = flag("alt");
    if (ev == "mouse_move") {
      e.type = InputEvent::Type::mouse_move;
      e.x = num("x", kMaxPixel, "pixels");
      e.y = num("y", kMaxPixel, "pixels");
    } else if (ev == "mouse_down" || ev == "mouse_up") {
      e.type = InputEvent::Type::mouse_button;
      e.press = ev == "mouse_down";
      if (j.contains("button") && !j["button"].is_string())
        throw Error(where + ": button must be \"left\", \"right\" or \"middle\"");
      const std::string b = j.value("button", "left");
      if (b != "left" && b != "right" && b != "middle")
        throw Error(where + ": button must be \"left\", \"right\" or \"middle\"");
      e.button = b == "left" ? 0 : b == "right" ? 1 : 2;
    } else if (ev == "scroll") {
      e.type = InputEvent::Type::scroll;
      e.y = num("dy", kMaxScroll, "wheel steps");
    } else if (ev == "key_down" || ev == "key_up") {
      e.type = InputEvent::Type::key;
      e.press = ev == "key_down";
      if (!j.contains("key") || !j["key"].is_string()) throw Error(where + ": " + ev + " needs a \"key\" name");
      e.key = key_code(j["key"], where);
    } else if (ev == "text") {
      e.type = InputEvent::Type::text;
      if (!j.contains("text") || !j["text"].is_string()) throw Error(where + ": text needs a \"text\" string");
      e.text = j["text"];
      if (e.text.size() > kMaxText)
        throw Error(where + ": text: at most " + std::to_string(kMaxText) + " bytes of typing per event, got " +
                    std::to_string(e.text.size()));
    } else if (ev == "command") {
      s.kind = ScriptStep::Kind::command;
      if (!j.contains("command") || !j["command"].is_object())
        throw Error(where + ": command needs a \"command\" object (see docs/commands.md)");
      s.command = model::dump_json(j["command"]);
    } else if (ev == "wait") {
      s.kind = ScriptStep::Kind::wait;
      const double f = num("frames", 1e6, "frames");
      if (f < 0 || f != std::floor(f)) throw Error(where + ": frames must be an integer within [0, 1000000]");
      s.frames = int(f);
    } else if (ev == "screenshot") {
      s.kind = ScriptStep::Kind::screenshot;
      if (!j.contains("path") || !j["path"].is_string() || j["path"].get_ref<const std::string&>().empty())
        throw Error(where + ": screenshot needs a \"path\"");
      s.path = j["path"];
    } else {
      throw Error(where + ": unknown event '" + excerpt(ev) + "' (mouse_move, mouse_down, mouse_up, scroll, key_down, "
                  "key_up, text, command, wait, screenshot)");
    }
    out.push_back(s);
  }
  return out;
}

std::string event_json(const InputEvent& e) {
  json j;
  switch (e.type) {
    case InputEvent::Type::mouse_move:
      j = {{"event", "mouse_move"}, {"x", e.x}, {"y", e.y}};
      break;
    case InputEvent::Type::mouse_button:
      j = {{"event", e.press ? "mouse_down" : "mouse_up"},
           {"button", e.button == 0 ? "left" : e.button == 1 ? "right" : "middle"}};
      break;
    case InputEvent::Type::scroll:
      j = {{"event", "scroll"}, {"dy", e.y}};
      break;
    case InputEvent::Type::key:
      if (key_name(e.key).empty()) return "";
      j = {{"event", e.press ? "key_down" : "key_up"}, {"key", key_name(e.key)}};
      break;
    case InputEvent::Type::text:
      j = {{"event", "text"}, {"text", e.text}};
      break;
  }
  if (e.ctrl) j["ctrl"] = true;
  if (e.shift) j["shift"] = true;
  if (e.alt) j["alt"] = true;
  return model::dump_json(j);
}

}  // namespace leman::app
