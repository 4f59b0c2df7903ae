#include "app/viewer/socket.h"

#include <algorithm>

#include "app/viewer/events.h"
#include "app/viewer/gizmos.h"
#include "core/error.h"
#include "core/memory.h"
#include "document/json_node.h"
#include "document/scene_io.h"

namespace leman::app {
namespace {

constexpr const char* kQueries = "state, scene, skin, project or handles";
constexpr const char* kLayers = "skin, muscles, bones, wireframe, anchors, fat";

json done(const std::string& error) { return error.empty() ? json{{"ok", true}} : json{{"ok", false}, {"error", error}}; }

json point(const Vec3& p) { return json::array({p.x(), p.y(), p.z()}); }

json pixel_or_null(const std::optional<ui::Pixel>& px) { return px ? json::array({px->x(), px->y()}) : json(nullptr); }

// {"event": ...}: one line of an event file, fed into the window's input path.
json on_event(Context& c, const std::string& line, const std::string& origin, std::string& screenshot) {
  const std::vector<ScriptStep> steps = parse_events(line, origin);
  if (steps.empty()) throw Error(origin + ": empty event");
  const ScriptStep& s = steps.front();
  if (s.kind == ScriptStep::Kind::command) return done(c.session.try_command(s.command, origin));
  if (s.kind == ScriptStep::Kind::wait) throw Error(origin + ": \"wait\" is for event files; send messages when you need them");
  if (s.kind == ScriptStep::Kind::screenshot) {
    screenshot = s.path;  // taken at the end of this frame
    return {{"ok", true}};
  }
  c.window.events().push_back(s.input);
  return {{"ok", true}};
}

// {"save": true | "PATH"}: the document's own file, or another.
json on_save(Context& c, const json& v, const std::string& origin) {
  std::string path;
  if (v.is_string())
    path = v.get<std::string>();
  else if (v.is_boolean() && v.get<bool>())
    path = c.session.path().empty() ? std::string("untitled.json") : c.session.path();
  else
    throw Error(origin + ": \"save\" is true (the document's file) or a path");
  return done(c.session.save(path));
}

// {"quit": true}: unsaved changes stay in the recovery file, as when the window is closed.
json on_quit(Context& c) {
  if (c.session.unsaved()) c.session.autosave();
  c.window.request_close();
  return {{"ok", true}};
}

// The median interval between the last frames (up to 60), ms; 0 before two frames.
double frame_ms(const ViewState& v) {
  const size_t n = size_t(std::min<long>(v.intervals, long(v.frame_intervals.size())));
  if (n == 0) return 0;
  auto sorted = v.frame_intervals;
  std::sort(sorted.begin(), sorted.begin() + long(n));
  return 1e3 * (n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]));
}

json state_query(const Context& c) {
  const ViewState& v = c.view;
  const model::Scene& s = c.scene();
  json sel = nullptr;
  if (v.selection == Selection::joint && v.joint >= 0)
    sel = {{"joint", s.skeleton.joints[size_t(v.joint)].name}};
  else if (v.selection == Selection::muscle && v.muscle >= 0)
    sel = {{"muscle", s.muscles[size_t(v.muscle)].name}};
  else if (v.selection == Selection::skin)
    sel = {{"vertex", v.vertex}};
  const Session& ses = c.session;
  return {{"ok", true},
          {"file", ses.path()},
          {"unsaved", ses.unsaved()},
          {"can_undo", ses.doc().can_undo()},
          {"can_redo", ses.doc().can_redo()},
          {"time", v.time},
          {"playing", v.playing},
          {"frame", v.frame},
          {"frame_ms", frame_ms(v)},
          {"selection", sel},
          {"camera", {{"eye", point(v.camera.eye())}, {"target", point(v.camera.target)}}},
          {"skin_vertices", long(c.stage.skin().rows())},
          {"simulation_steps", c.stage.steps()},
          {"max_penetration", c.stage.report().max_penetration},
          {"busy", ses.busy()},
          {"rig_error", c.stage.rig_error()}};
}

json skin_query(const Context& c, const json& j) {
  const Positions& skin = c.stage.skin();
  json out = {{"ok", true}, {"vertices", long(skin.rows())}};
  if (skin.rows() > 0) {
    const Vec3 lo = skin.colwise().minCoeff().transpose(), hi = skin.colwise().maxCoeff().transpose();
    out["bounds"] = {point(lo), point(hi)};
    if (j.contains("positions") && j["positions"] == true) {
      check_memory(double(skin.rows()) * 200, "skin: the positions of " + std::to_string(skin.rows()) + " vertices",
                   "ask for the bounds only");
      json p = json::array();
      for (long i = 0; i < skin.rows(); ++i) p.push_back({skin(i, 0), skin(i, 1), skin(i, 2)});
      out["positions"] = p;
    }
  }
  return out;
}

// {"query": "project", "point" | "joint" | "muscle": ...}: where a world point, a joint or a
// muscle's centre (at the current posture) is in the window, in mouse pixels.
json project_query(const Context& c, const json& j, const std::string& origin) {
  Vec3 p;
  if (j.contains("point")) {
    const json& v = j["point"];
    if (!v.is_array() || v.size() != 3 || !v[0].is_number() || !v[1].is_number() || !v[2].is_number())
      throw Error(origin + ": project: \"point\" is [x, y, z]");
    p = Vec3(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
    if (!(p.cwiseAbs().maxCoeff() <= 1e9)) throw Error(origin + ": project: \"point\" must lie within 1e9 m of the origin");
  } else if (j.contains("joint")) {
    if (!j["joint"].is_string()) throw Error(origin + ": project: \"joint\" is a joint name");
    const int k = c.scene().skeleton.find(j["joint"].get<std::string>());
    if (k < 0) throw Error(origin + ": project: joint '" + excerpt(j["joint"].get<std::string>()) + "' does not exist");
    p = c.joints()[size_t(k)].translation();
  } else if (j.contains("muscle")) {
    if (!j["muscle"].is_string()) throw Error(origin + ": project: \"muscle\" is a muscle name");
    const std::string name = j["muscle"];
    const int k = c.scene().find_muscle(name);
    if (k < 0) throw Error(origin + ": project: muscle '" + excerpt(name) + "' does not exist");
    const model::Rig* rig = c.stage.rig();
    if (!rig) throw Error(origin + ": project: the rig is not built (" + c.stage.rig_error() + ")");
    const auto acts = c.activations();
    const auto xf = rig->muscle_transforms(c.joints(), &acts);
    if (size_t(k) >= xf.size()) throw Error(origin + ": project: the rig is being rebuilt");
    p = xf[size_t(k)].translation();
  } else {
    throw Error(origin + ": project: give \"point\", \"joint\" or \"muscle\"");
  }
  int w = 1, h = 1;
  c.size(w, h);
  return {{"ok", true}, {"world", point(p)}, {"pixel", pixel_or_null(ui::project(c.view.camera, w, h, p))}};
}

// {"query": "handles"}: where each handle of the selection is in the window.
json handles_query(const Context& c, const std::string& origin) {
  const auto g = selection_gizmo(c);
  if (!g) throw Error(origin + ": handles: no muscle, and no joint with DOFs, is selected (or that layer is hidden)");
  int w = 1, h = 1;
  c.size(w, h);
  json out = json::object();
  for (const ui::Handle hd : {ui::Handle::rotate_x, ui::Handle::rotate_y, ui::Handle::rotate_z, ui::Handle::scale_x,
                              ui::Handle::scale_y, ui::Handle::scale_z, ui::Handle::scale_uniform})
    out[ui::handle_name(hd)] = pixel_or_null(ui::handle_pixel(*g, c.view.camera, w, h, hd));
  return {{"ok", true}, {"handles", out}, {"center", pixel_or_null(ui::project(c.view.camera, w, h, g->center))}};
}

json on_query(Context& c, const json& j, const std::string& origin) {
  if (!j["query"].is_string()) throw Error(origin + ": \"query\" is " + kQueries);
  const std::string q = j["query"];
  if (q == "scene") return {{"ok", true}, {"scene", json::parse(model::scene_to_json(c.scene()))}};  // our own text
  if (q == "state") return state_query(c);
  if (q == "skin") return skin_query(c, j);
  if (q == "project") return project_query(c, j, origin);
  if (q == "handles") return handles_query(c, origin);
  throw Error(origin + ": unknown query '" + excerpt(q) + "' (" + kQueries + ")");
}

// {"show": {"skin": false, ...}}: the View menu's layers (a hidden layer is not picked). Every
// entry is checked before any is applied.
json on_show(Context& c, const json& v, const std::string& origin) {
  if (!v.is_object()) throw Error(origin + ": \"show\" is an object such as {\"skin\": false} (" + kLayers + ")");
  Layers& l = c.view.show;
  std::vector<std::pair<bool*, bool>> set;
  for (auto it = v.begin(); it != v.end(); ++it) {
    bool* flag = it.key() == "skin" ? &l.skin : it.key() == "muscles" ? &l.muscles
               : it.key() == "bones" ? &l.bones : it.key() == "wireframe" ? &l.wireframe
               : it.key() == "anchors" ? &l.anchors : it.key() == "fat" ? &l.fat : nullptr;
    if (!flag) throw Error(origin + ": show: unknown layer '" + excerpt(it.key()) + "' (" + kLayers + ")");
    if (!it->is_boolean()) throw Error(origin + ": show: '" + excerpt(it.key()) + "' must be true or false");
    set.emplace_back(flag, it->get<bool>());
  }
  for (auto& [flag, on] : set) *flag = on;
  return {{"ok", true}};
}

}  // namespace

json answer_message(Context& c, const std::string& line, const std::string& origin, std::string& screenshot) {
  model::JsonOptions read;
  read.one_line = true;
  const json j = model::parse_json(line, origin, read);  // depth, size and UTF-8 checked
  if (!j.is_object()) throw Error(origin + ": a message is a JSON object");
  if (j.contains("cmd")) return done(c.session.try_command(line, origin));
  if (j.contains("event")) return on_event(c, line, origin, screenshot);
  if (j.contains("save")) return on_save(c, j["save"], origin);
  if (j.contains("quit")) return on_quit(c);
  if (j.contains("query")) return on_query(c, j, origin);
  if (j.contains("show")) return on_show(c, j["show"], origin);
  throw Error(origin + ": a message has \"cmd\" (a command), \"event\", \"query\", \"show\", \"save\" or \"quit\"");
}

std::string reply_line(Context& c, const std::string& line, const std::string& origin, std::string& screenshot) {
  // Whatever a message holds, it gets one answer and the session goes on: a reply is dumped with
  // bad UTF-8 replaced (a message may quote bytes that are not), and no exception leaves.
  try {
    return model::dump_json(answer_message(c, line, origin, screenshot));
  } catch (const Error& e) {
    return model::dump_json(json{{"ok", false}, {"error", e.what()}});
  } catch (const json::exception& e) {  // a value of the wrong type where one was read
    return model::dump_json(json{{"ok", false}, {"error", origin + ": " + e.what()}});
  } catch (const std::bad_alloc&) {
    return model::dump_json(json{{"ok", false}, {"error", origin + ": out of memory answering this message"}});
  } catch (const std::exception& e) {
    return model::dump_json(json{{"ok", false}, {"error", origin + ": internal error: " + excerpt(e.what(), 200)}});
  }
}

void SocketServer::serve(Context& c, std::string& screenshot) {
  for (auto& r : listener_.take()) r->reply.set_value(reply_line(c, r->line, r->origin, screenshot));
}

}  // namespace leman::app
