#include "document/commands.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <unordered_map>

#include "core/error.h"
#include "core/memory.h"
#include "document/json_node.h"
#include "implicit/sculpt.h"
#include "implicit/sculpt_session.h"
#include "document/refine.h"
#include "document/rig_build.h"
#include "document/scene_io.h"

namespace leman::model {
namespace {

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

[[noreturn]] void fail(const std::string& origin, const std::string& cmd, const std::string& what) {
  throw Error(origin + ": " + cmd + ": " + what);
}

// The command's keys must all be known.
void allow(const json& c, const std::string& origin, const std::string& cmd,
           std::initializer_list<const char*> keys) {
  for (auto it = c.begin(); it != c.end(); ++it) {
    bool ok = it.key() == "cmd";
    for (const char* k : keys) ok = ok || it.key() == k;
    if (!ok) {
      std::string list;
      for (const char* k : keys) list += std::string(list.empty() ? "" : ", ") + k;
      fail(origin, cmd, "unknown key '" + excerpt(it.key()) + "' (" +
                            (list.empty() ? "it takes no keys" : "expected: " + list) + ")");
    }
  }
}

const json& need(const json& c, const char* key, const std::string& origin, const std::string& cmd) {
  if (!c.contains(key)) fail(origin, cmd, std::string("missing key '") + key + "'");
  return c[key];
}

double number(const json& v, const std::string& origin, const std::string& cmd, const char* key) {
  if (!v.is_number() || !std::isfinite(v.get<double>()))
    fail(origin, cmd, std::string("'") + key + "' must be a number, got " + json_excerpt(v));
  return v.get<double>();
}

std::string text(const json& v, const std::string& origin, const std::string& cmd, const char* key) {
  if (!v.is_string()) fail(origin, cmd, std::string("'") + key + "' must be a string, got " + json_excerpt(v));
  return v.get<std::string>();
}

// The scene as a document to edit (our own text: no limits needed).
json scene_document(const Scene& s) { return json::parse(scene_to_json(s)); }

// Checks a modified scene's document with the scene-file parser (so commands and files agree),
// keeping the in-memory sculpted level sets of `src` (the document only names their sidecars).
Scene reparse(const Scene& src, const json& doc, const std::string& origin) {
  Scene out = parse_scene_json(doc, origin, src.directory, false);
  std::unordered_map<std::string, const Muscle*> before;
  for (const auto& m : src.muscles) before.emplace(m.name, &m);
  for (auto& m : out.muscles) {
    const auto it = before.find(m.name);
    if (it == before.end()) continue;
    m.sculpted = it->second->sculpted;
    m.sculpt_file = it->second->sculpt_file;
    m.sculpt_digest = it->second->sculpt_digest;
  }
  if (out.skin.source == "layers") out.skin_layers = src.skin_layers;
  if (out.skin.source == "layers" && !out.skin_layers)
    throw Error(origin + ": skin.source: \"layers\" needs the skin's own layers, which this scene does not "
                "have (a refined scene, or one saved with them, has them); use \"generate\" or \"mesh\"");
  out.file = src.file;
  return out;
}

Scene revalidate(const Scene& s, const std::string& origin) { return reparse(s, scene_document(s), origin); }

Scene set_dof(Scene s, const json& c, const std::string& o) {
  allow(c, o, "set_dof", {"joint", "axis", "value"});
  const std::string name = text(need(c, "joint", o, "set_dof"), o, "set_dof", "joint");
  const int j = s.skeleton.find(name);
  if (j < 0) fail(o, "set_dof", "joint '" + excerpt(name) + "' does not exist");
  const Joint& jt = s.skeleton.joints[size_t(j)];
  const std::string axis = text(need(c, "axis", o, "set_dof"), o, "set_dof", "axis");
  int d = -1;
  for (size_t k = 0; k < jt.dofs.size(); ++k)
    if (axis.size() == 1 && jt.dofs[k].axis == axis[0]) d = int(k);
  if (d < 0) fail(o, "set_dof", "joint '" + excerpt(name) + "' has no DOF about axis '" + excerpt(axis) + "'");
  const double v = number(need(c, "value", o, "set_dof"), o, "set_dof", "value");
  const Dof& dof = jt.dofs[size_t(d)];
  if (v < dof.min_deg || v > dof.max_deg)
    fail(o, "set_dof", "value " + fmt(v) + " is outside the limits [" + fmt(dof.min_deg) + ", " +
                           fmt(dof.max_deg) + "] degrees");
  s.pose.dofs[s.skeleton.dof_offset(j) + d] = v;
  return s;
}

Scene add_key(Scene s, const json& c, const std::string& o) {
  allow(c, o, "add_key",
        {"time", "joints", "root", "activations", "tension", "continuity", "bias", "ease_in", "ease_out"});
  const double t = number(need(c, "time", o, "add_key"), o, "add_key", "time");
  for (const auto& k : s.animation.keys)
    if (std::abs(k.time - t) < 1e-9) fail(o, "add_key", "a key already exists at time " + fmt(t) + " s");
  // The key records the current posture unless joint values are given; parse through the scene
  // reader so the limits and counts are checked the same way as in files.
  json key = c;
  key.erase("cmd");
  if (!key.contains("joints")) {
    json joints = json::object();
    for (size_t j = 0, off = 0; j < s.skeleton.joints.size(); off += s.skeleton.joints[j].dofs.size(), ++j) {
      const auto& jt = s.skeleton.joints[j];
      if (jt.dofs.empty()) continue;
      std::vector<double> v;
      for (size_t d = 0; d < jt.dofs.size(); ++d) v.push_back(s.pose.dofs[long(off + d)]);
      joints[jt.name] = v;
    }
    key["joints"] = joints;
    if (!key.contains("root") && s.skeleton.joints[0].translate)
      key["root"] = {s.pose.root.x(), s.pose.root.y(), s.pose.root.z()};
  }
  json doc = scene_document(s);
  auto& keys = doc["animation"]["keys"];
  size_t at = 0;
  while (at < keys.size() && keys[at]["time"].get<double>() < t) ++at;
  keys.insert(keys.begin() + long(at), key);
  return reparse(s, doc, o + ": add_key");
}

Scene remove_key(Scene s, const json& c, const std::string& o) {
  allow(c, o, "remove_key", {"time"});
  const double t = number(need(c, "time", o, "remove_key"), o, "remove_key", "time");
  auto& keys = s.animation.keys;
  for (size_t i = 0; i < keys.size(); ++i)
    if (std::abs(keys[i].time - t) < 1e-9) {
      keys.erase(keys.begin() + long(i));
      return s;
    }
  fail(o, "remove_key", "no key at time " + fmt(t) + " s");
}

// Retimes a key posture: the key at `from` moves to `to` (keys stay sorted by time).
Scene move_key(Scene s, const json& c, const std::string& o) {
  allow(c, o, "move_key", {"from", "to"});
  const double from = number(need(c, "from", o, "move_key"), o, "move_key", "from");
  const double to = number(need(c, "to", o, "move_key"), o, "move_key", "to");
  if (!(to >= 0) || to > 1e6) fail(o, "move_key", "'to' must be a time within [0, 1000000] s");
  auto& keys = s.animation.keys;
  int k = -1;
  for (size_t i = 0; i < keys.size(); ++i) {
    if (std::abs(keys[i].time - from) < 1e-9) k = int(i);
    else if (std::abs(keys[i].time - to) < 1e-9) fail(o, "move_key", "a key already exists at time " + fmt(to) + " s");
  }
  if (k < 0) fail(o, "move_key", "no key at time " + fmt(from) + " s");
  keys[size_t(k)].time = to;
  std::stable_sort(keys.begin(), keys.end(), [](const KeyPosture& a, const KeyPosture& b) { return a.time < b.time; });
  return s;
}

Scene set_muscle(Scene s, const json& c, const std::string& o) {
  allow(c, o, "set_muscle",
        {"muscle", "link", "axes", "exponents", "keys", "threshold", "position", "rotation", "span"});
  const std::string name = text(need(c, "muscle", o, "set_muscle"), o, "set_muscle", "muscle");
  const int m = s.find_muscle(name);
  if (m < 0) fail(o, "set_muscle", "muscle '" + excerpt(name) + "' does not exist");
  if (s.muscles[size_t(m)].sculpted)
    for (const char* k : {"axes", "exponents", "keys", "threshold"})
      if (c.contains(k))
        fail(o, "set_muscle", "muscle '" + name + "' is sculpted: its shape is its level set, '" +
                                  k + "' no longer applies");
  json doc = scene_document(s);
  json& mj = doc["muscles"][size_t(m)];
  for (auto it = c.begin(); it != c.end(); ++it)
    if (it.key() != "cmd" && it.key() != "muscle") mj[it.key()] = *it;
  return reparse(s, doc, o + ": set_muscle");
}

// The name of the muscle on the other side of the character: "l_" <-> "r_" as a prefix, ".L" <->
// ".R" as a suffix (Blender's convention), or "left" <-> "right" anywhere (lower or capitalised).
// Empty when the name has none of them.
std::string mirrored_name(const std::string& n) {
  auto starts = [&](const char* p) { return n.rfind(p, 0) == 0; };
  auto ends = [&](const std::string& x) {
    return n.size() >= x.size() && n.compare(n.size() - x.size(), x.size(), x) == 0;
  };
  if (starts("l_")) return "r_" + n.substr(2);
  if (starts("r_")) return "l_" + n.substr(2);
  if (starts("L_")) return "R_" + n.substr(2);
  if (starts("R_")) return "L_" + n.substr(2);
  for (const auto& [a, b] : {std::pair<std::string, std::string>{".L", ".R"}, {".R", ".L"},
                             {".l", ".r"}, {".r", ".l"}})
    if (ends(a)) return n.substr(0, n.size() - a.size()) + b;
  for (const auto& [a, b] : {std::pair<std::string, std::string>{"left", "right"}, {"right", "left"},
                             {"Left", "Right"}, {"Right", "Left"}}) {
    const size_t at = n.find(a);
    if (at != std::string::npos) return n.substr(0, at) + b + n.substr(at + a.size());
  }
  return {};
}

// A 3-vector of finite numbers.
Vec3 point(const json& v, const std::string& o, const char* key) {
  if (!v.is_array() || v.size() != 3)
    fail(o, "sculpt", std::string("'") + key + "' must be [x, y, z] in metres, got " + excerpt(v.dump()));
  Vec3 p;
  for (size_t k = 0; k < 3; ++k) p[long(k)] = number(v[k], o, "sculpt", key);
  if (p.cwiseAbs().maxCoeff() > 1e9) fail(o, "sculpt", std::string("'") + key + "' must lie within 1e9 m of the origin");
  return p;
}

// One stroke of `brush` along `path` (the muscle's own frame) with the session: only the voxels
// the dabs reach change. Empty when no voxel changed.
std::optional<implicit::LevelSet> stroke_level_set(const implicit::LevelSet& base,
                                                   const implicit::BrushSettings& brush,
                                                   const implicit::Symmetry& symmetry,
                                                   const std::vector<Vec3>& path) {
  implicit::SculptSession session(base);
  session.begin_stroke(brush, symmetry);
  session.dabs(implicit::lay_dabs(path, brush.spacing * brush.radius));
  session.end_stroke();
  if (session.take_change().empty()) return std::nullopt;
  return session.finish();
}

// A brush stroke on a muscle's level set along world points of the current posture (`path`, or
// one `centre`); the points are taken into the muscle's own frame, so the sculpt moves (and
// bulges) with the muscle. The brush engine edits the level set in place (implicit/brush.h); a
// stroke that reaches no voxel leaves the scene as it was. `symmetry` mirrors the stroke in the
// planes x, y, z of the muscle's frame through its origin, and "mirror" repeats it on the muscle
// whose name mirrors this one, across the character's mid-plane: x = 0 of the world at the rest
// posture (the stroke's points are carried there through the muscle's frame, so the posture does
// not matter).
Scene sculpt_cmd(Scene s, const json& c, const std::string& o) {
  allow(c, o, "sculpt", {"muscle", "brush", "centre", "path", "radius", "strength", "falloff", "spacing", "symmetry"});
  const std::string name = text(need(c, "muscle", o, "sculpt"), o, "sculpt", "muscle");
  const int m = s.find_muscle(name);
  if (m < 0) fail(o, "sculpt", "muscle '" + excerpt(name) + "' does not exist");
  implicit::BrushSettings brush;
  try {
    brush.brush = implicit::parse_brush(text(need(c, "brush", o, "sculpt"), o, "sculpt", "brush"));
    if (c.contains("falloff")) brush.falloff = implicit::parse_falloff(text(c["falloff"], o, "sculpt", "falloff"));
  } catch (const Error& e) {
    fail(o, "sculpt", e.what());
  }
  if (c.contains("centre") == c.contains("path")) fail(o, "sculpt", "give either 'centre' or 'path'");
  std::vector<Vec3> path;
  if (c.contains("centre")) {
    path.push_back(point(c["centre"], o, "centre"));
  } else {
    const json& pj = c["path"];
    if (!pj.is_array() || pj.empty()) fail(o, "sculpt", "'path' must be a non-empty list of [x, y, z] points");
    for (const json& q : pj) path.push_back(point(q, o, "path"));
  }
  brush.radius = number(need(c, "radius", o, "sculpt"), o, "sculpt", "radius");
  // A brush is a hand's size at most: a larger one reaches far beyond the muscle (at 3 mm voxels
  // a 1 m brush is some 10^8 voxels of work a dab).
  if (!(brush.radius > 0 && brush.radius <= 0.25)) fail(o, "sculpt", "'radius' must be within (0, 0.25] m");
  // add / subtract: the sphere's radius is radius * strength, the whole brush by default.
  const bool sphere = brush.brush == implicit::Brush::add || brush.brush == implicit::Brush::subtract;
  brush.strength = c.contains("strength") ? number(c["strength"], o, "sculpt", "strength") : (sphere ? 1.0 : 0.5);
  if (brush.strength <= 0 || brush.strength > 1) fail(o, "sculpt", "'strength' must be within (0, 1]");
  if (c.contains("spacing")) brush.spacing = number(c["spacing"], o, "sculpt", "spacing");
  if (!(brush.spacing > 0 && brush.spacing <= 4)) fail(o, "sculpt", "'spacing' must be within (0, 4] radii");
  double length = 0;
  for (size_t k = 1; k < path.size(); ++k) length += (path[k] - path[k - 1]).norm();
  // The dabs are counted before they are laid: a long path with a tiny spacing is refused.
  constexpr double kMaxDabs = 100000;
  if (length / (brush.spacing * brush.radius) > kMaxDabs)
    fail(o, "sculpt", "the path is " + fmt(length) + " m: over " + fmt(kMaxDabs) + " dabs at this radius and spacing");
  implicit::Symmetry symmetry;
  bool mirror = false;
  if (c.contains("symmetry")) {
    json sj = c["symmetry"];
    if (sj.is_string()) sj = json::array({sj});
    if (!sj.is_array()) fail(o, "sculpt", "'symmetry' must be a list of \"x\", \"y\", \"z\" and \"mirror\", got " + excerpt(sj.dump()));
    for (const json& a : sj) {
      const std::string axis = text(a, o, "sculpt", "symmetry");
      if (axis == "x") symmetry.x = true;
      else if (axis == "y") symmetry.y = true;
      else if (axis == "z") symmetry.z = true;
      else if (axis == "mirror") mirror = true;
      else fail(o, "sculpt", "unknown symmetry '" + excerpt(axis) + "' (expected x, y, z or mirror)");
    }
  }
  int other = -1;
  if (mirror) {
    const std::string twin = mirrored_name(name);
    if (twin.empty()) fail(o, "sculpt", "symmetry 'mirror': the name '" + excerpt(name) + "' has no side (l_/r_, left/right, .L/.R)");
    other = s.find_muscle(twin);
    if (other < 0) fail(o, "sculpt", "symmetry 'mirror': muscle '" + twin + "' does not exist");
  }
  Rig placement;
  place_muscles(s, placement);
  const auto posed = placement.muscle_transforms(s.skeleton.forward(s.pose));
  std::vector<Vec3> local(path.size());
  for (size_t k = 0; k < path.size(); ++k) local[k] = posed[size_t(m)].inverse() * path[k];
  try {
    const auto sculpted = stroke_level_set(muscle_level_set(s, size_t(m)), brush, symmetry, local);
    std::optional<implicit::LevelSet> twin;
    if (other >= 0) {
      const auto rest = placement.muscle_transforms(s.skeleton.forward(s.skeleton.rest_pose()));
      const Eigen::DiagonalMatrix<double, 3> flip(-1, 1, 1);
      std::vector<Vec3> mirrored(path.size());
      for (size_t k = 0; k < path.size(); ++k)
        mirrored[k] = rest[size_t(other)].inverse() * (flip * (rest[size_t(m)] * local[k]));
      twin = stroke_level_set(muscle_level_set(s, size_t(other)), brush, symmetry, mirrored);
    }
    if (sculpted) s.muscles[size_t(m)].sculpted = std::make_shared<const implicit::LevelSet>(*sculpted);
    if (twin) s.muscles[size_t(other)].sculpted = std::make_shared<const implicit::LevelSet>(*twin);
  } catch (const Error& e) {
    fail(o, "sculpt", e.what());
  }
  return s;
}

// Binding: pin every skin vertex within `radius` of a joint (rest pose) to that joint's frame.
Scene add_pin_cmd(Scene s, const json& c, const std::string& o) {
  allow(c, o, "add_pin", {"joint", "radius"});
  json doc = scene_document(s);
  json pin = c;
  pin.erase("cmd");
  doc["pins"].push_back(pin);
  return reparse(s, doc, o + ": add_pin");
}

Scene remove_pin_cmd(Scene s, const json& c, const std::string& o) {
  allow(c, o, "remove_pin", {"joint"});
  const std::string joint = text(need(c, "joint", o, "remove_pin"), o, "remove_pin", "joint");
  const size_t before = s.pins.size();
  s.pins.erase(std::remove_if(s.pins.begin(), s.pins.end(),
                              [&](const PinRegion& p) { return p.joint == joint; }),
               s.pins.end());
  if (s.pins.size() == before) fail(o, "remove_pin", "no pin region on joint '" + excerpt(joint) + "'");
  return s;
}

// A paint stroke on the skin's fat or tissue (centre in rest-pose world coordinates).
Scene paint_cmd(Scene s, const json& c, const std::string& o, const std::string& cmd) {
  allow(c, o, cmd, {"mode", "centre", "path", "radius", "amount", "falloff", "symmetry"});
  json doc = scene_document(s);
  json stroke = c;
  stroke.erase("cmd");
  doc[cmd == "paint_fat" ? "fat_paint" : "tissue_paint"].push_back(stroke);
  return reparse(s, doc, o + ": " + cmd);
}

Scene set_section_cmd(Scene s, const json& c, const std::string& o, const std::string& cmd,
                      const std::string& section) {
  json patch = c;
  patch.erase("cmd");
  set_section(s, section, patch.dump(), o + ": " + cmd);
  return s;
}

// Several DOFs (and the root) at once, one undo step: what a drag with inverse kinematics gives.
Scene set_pose_cmd(const Scene& s, const json& c, const std::string& o) {
  allow(c, o, "set_pose", {"joints", "root"});
  json doc = scene_document(s);
  if (c.contains("joints")) {
    if (!c["joints"].is_object()) fail(o, "set_pose", "'joints' must map joint names to DOF values");
    for (auto it = c["joints"].begin(); it != c["joints"].end(); ++it) doc["pose"]["joints"][it.key()] = *it;
  }
  if (c.contains("root")) doc["pose"]["root"] = c["root"];
  return reparse(s, doc, o + ": set_pose");
}

// Construction: the skeleton and the muscles, edited as the scene file's JSON and re-read by the
// scene parser, so every value is checked exactly as in a file.
Scene add_joint_cmd(const Scene& s, const json& c, const std::string& o) {
  allow(c, o, "add_joint", {"name", "parent", "offset", "rest_rotation", "dofs", "translate"});
  json doc = scene_document(s);
  json joint = c;
  joint.erase("cmd");
  if (!joint.contains("parent")) fail(o, "add_joint", "missing key 'parent' (a joint name; only the first joint is a root)");
  doc["skeleton"]["joints"].push_back(joint);
  return reparse(s, doc, o + ": add_joint");
}

// A new parent for joint j, keeping where the joint is in the rest pose: its offset and rest
// rotation re-expressed on the new parent (unless the command gives them).
void reparent(const Scene& s, int j, const json& c, const std::string& o, json& jj) {
  const Skeleton& sk = s.skeleton;
  const std::string parent = text(c["parent"], o, "set_joint", "parent");
  const int p = sk.find(parent);
  if (p < 0) fail(o, "set_joint", "parent joint '" + excerpt(parent) + "' does not exist");
  if (j == 0) fail(o, "set_joint", "the root joint has no parent");
  if (p == j) fail(o, "set_joint", "joint '" + sk.joints[size_t(j)].name + "' cannot be its own parent");
  for (int a = p; a >= 0; a = sk.joints[size_t(a)].parent)
    if (a == j)
      fail(o, "set_joint", "joint '" + parent + "' is below '" + sk.joints[size_t(j)].name +
                               "'; a joint cannot hang from its own child");
  if (s.skin.source == "layers")
    fail(o, "set_joint", "the skin has its own layers (source \"layers\"), whose anchors refer to the joints in order; re-parenting would reorder them");
  const Joint& jt = sk.joints[size_t(j)];
  if (jt.translate) fail(o, "set_joint", "joint '" + jt.name + "' carries the root translation and cannot be re-parented");
  const auto rest = sk.forward(sk.rest_pose());
  const Iso3 old_local = rest[size_t(jt.parent)].inverse() * rest[size_t(j)];
  const Iso3 new_local = rest[size_t(p)].inverse() * rest[size_t(j)];
  // The DOFs' rest rotation stays after the rest rotation: take it off, then put the rest back.
  const Mat3 dofs_at_rest = euler_xyz_deg(jt.rest_rotation).transpose() * old_local.linear();
  const Mat3 rest_rotation = new_local.linear() * dofs_at_rest.transpose();
  Vec3 e = euler_xyz_deg_of(rest_rotation);
  for (int i = 0; i < 3; ++i)
    if (std::abs(e[i]) < 1e-9) e[i] = 0;  // no -0 or 1e-15 noise in the file
  jj["parent"] = parent;
  if (!c.contains("offset")) jj["offset"] = {new_local.translation().x(), new_local.translation().y(), new_local.translation().z()};
  if (!c.contains("rest_rotation")) jj["rest_rotation"] = {e.x(), e.y(), e.z()};
}

Scene set_joint_cmd(const Scene& s, const json& c, const std::string& o) {
  allow(c, o, "set_joint", {"name", "parent", "offset", "rest_rotation", "dofs", "translate"});
  const std::string name = text(need(c, "name", o, "set_joint"), o, "set_joint", "name");
  const int j = s.skeleton.find(name);
  if (j < 0) fail(o, "set_joint", "joint '" + excerpt(name) + "' does not exist");
  json doc = scene_document(s);
  json& jj = doc["skeleton"]["joints"][size_t(j)];
  for (auto it = c.begin(); it != c.end(); ++it)
    if (it.key() != "cmd" && it.key() != "parent") jj[it.key()] = *it;
  if (c.contains("parent")) reparent(s, j, c, o, jj);
  if (c.contains("dofs")) {
    // The same axes with new limits keep the recorded values, clamped into the limits; other
    // axes make the values recorded for the old DOFs meaningless, so they go.
    const auto& old = s.skeleton.joints[size_t(j)].dofs;
    const json& nd = c["dofs"];
    bool same_axes = nd.is_array() && nd.size() == old.size();
    std::vector<std::pair<double, double>> limits;
    for (size_t d = 0; same_axes && d < old.size(); ++d) {
      const json& e = nd[d];
      same_axes = e.is_object() && e.contains("axis") && e["axis"].is_string() &&
                  e["axis"].get<std::string>() == std::string(1, old[d].axis) && e.contains("min") &&
                  e["min"].is_number() && e.contains("max") && e["max"].is_number();
      if (same_axes) limits.push_back({e["min"].get<double>(), e["max"].get<double>()});
    }
    auto fix = [&](json& joints) {
      if (!joints.is_object() || !joints.contains(name)) return;
      json& v = joints[name];
      if (!same_axes || !v.is_array() || v.size() != limits.size()) {
        joints.erase(name);
        return;
      }
      for (size_t d = 0; d < limits.size(); ++d)
        if (v[d].is_number() && limits[d].first <= limits[d].second)
          v[d] = std::clamp(v[d].get<double>(), limits[d].first, limits[d].second);
    };
    for (auto& k : doc["animation"]["keys"]) fix(k["joints"]);
    fix(doc["pose"]["joints"]);
  }
  return reparse(s, doc, o + ": set_joint");
}

Scene remove_joint_cmd(const Scene& s, const json& c, const std::string& o) {
  allow(c, o, "remove_joint", {"name"});
  const std::string name = text(need(c, "name", o, "remove_joint"), o, "remove_joint", "name");
  const int j = s.skeleton.find(name);
  if (j < 0) fail(o, "remove_joint", "joint '" + excerpt(name) + "' does not exist");
  if (j == 0) fail(o, "remove_joint", "the root joint cannot be removed");
  for (const auto& jt : s.skeleton.joints)
    if (jt.parent == j) fail(o, "remove_joint", "joint '" + name + "' has child '" + jt.name + "'; remove it first");
  for (const auto& m : s.muscles)
    if (m.link == name || (m.span && m.span->insertion_link == name))
      fail(o, "remove_joint", "muscle '" + m.name + "' is attached to joint '" + name + "'; remove it first");
  for (const auto& p : s.pins)
    if (p.joint == name) fail(o, "remove_joint", "a pin region is on joint '" + name + "'; remove it first");
  if (s.skin_layers) fail(o, "remove_joint", "the skin's layers refer to the joints; regenerate the skin first");
  json doc = scene_document(s);
  doc["skeleton"]["joints"].erase(size_t(j));
  for (auto& k : doc["animation"]["keys"]) k["joints"].erase(name);
  doc["pose"]["joints"].erase(name);
  return reparse(s, doc, o + ": remove_joint");
}

Scene add_muscle_cmd(const Scene& s, const json& c, const std::string& o) {
  json doc = scene_document(s);
  json m = c;
  m.erase("cmd");
  if (m.contains("sculpt")) fail(o, "add_muscle", "a new muscle has no sculpt; use the sculpt command");
  doc["muscles"].push_back(m);
  return reparse(s, doc, o + ": add_muscle");
}

Scene remove_muscle_cmd(const Scene& s, const json& c, const std::string& o) {
  allow(c, o, "remove_muscle", {"name"});
  const std::string name = text(need(c, "name", o, "remove_muscle"), o, "remove_muscle", "name");
  const int m = s.find_muscle(name);
  if (m < 0) fail(o, "remove_muscle", "muscle '" + excerpt(name) + "' does not exist");
  json doc = scene_document(s);
  doc["muscles"].erase(size_t(m));
  for (auto& k : doc["animation"]["keys"])
    if (k.contains("activations")) k["activations"].erase(name);
  return reparse(s, doc, o + ": remove_muscle");
}

// A finer skin: remeshed (or Loop-subdivided) with every layer carried over.
Scene refine_cmd(const Scene& s, const json& c, const std::string& o, const ProgressFn& progress) {
  allow(c, o, "refine", {"factor", "edge_length", "subdivide"});
  RefineOptions opt;
  if (c.contains("factor")) opt.factor = number(c["factor"], o, "refine", "factor");
  if (c.contains("edge_length")) opt.edge_length = number(c["edge_length"], o, "refine", "edge_length");
  if (c.contains("factor") == c.contains("edge_length"))
    fail(o, "refine", "give exactly one of 'factor' and 'edge_length'");
  if (c.contains("factor") && !(opt.factor >= 1 && opt.factor <= 64))
    fail(o, "refine", "'factor' must be within [1, 64]");
  if (c.contains("edge_length") && !(opt.edge_length > 0 && opt.edge_length <= 1))
    fail(o, "refine", "'edge_length' must be within (0, 1] m");
  if (c.contains("subdivide")) {
    const std::string how = text(c["subdivide"], o, "refine", "subdivide");
    if (how != "remesh" && how != "loop") fail(o, "refine", "'subdivide' must be \"remesh\" or \"loop\"");
    opt.loop = how == "loop";
  }
  opt.progress = progress;
  try {
    const Rig rig = build_rig(s, progress ? ProgressFn([&](double f, const std::string& st) {
                                  return progress(0.3 * f, st);
                                })
                                          : ProgressFn());
    return refine_scene(s, rig, opt);
  } catch (const Error& e) {
    fail(o, "refine", e.what());
  }
}

}  // namespace

void Document::commit(Scene next) {
  const double bytes = scene_bytes(scene_, &next);
  undo_.push_back({std::move(scene_), bytes});
  undo_bytes_ += bytes;
  scene_ = std::move(next);
  redo_.clear();
  trim_history();
}

void Document::trim_history() {
  // The oldest steps go first; the last one always stays, so a command can be undone.
  double budget = double(uint64_t(1) << 30);
  try {
    budget = 0.25 * double(memory_budget());
  } catch (const Error&) {  // a malformed LEMAN_MEMORY_LIMIT is reported where work is checked
  }
  while (undo_.size() > 1 && (undo_.size() > kMaxUndoSteps || undo_bytes_ > budget)) {
    undo_bytes_ -= undo_.front().bytes;
    undo_.pop_front();
    ++dropped_;
  }
}

bool Document::undo() {
  if (undo_.empty()) return false;
  Step back = std::move(undo_.back());
  undo_.pop_back();
  undo_bytes_ -= back.bytes;
  redo_.push_back({std::move(scene_), back.bytes});
  scene_ = std::move(back.scene);
  return true;
}

bool Document::redo() {
  if (redo_.empty()) return false;
  Step next = std::move(redo_.back());
  redo_.pop_back();
  undo_.push_back({std::move(scene_), next.bytes});
  undo_bytes_ += next.bytes;
  scene_ = std::move(next.scene);
  return true;
}

void Document::apply(const std::string& command_json, const std::string& origin) {
  JsonOptions read;
  read.what = "JSON command";
  read.one_line = true;
  const json c = parse_json(command_json, origin, read);
  if (!c.is_object() || !c.contains("cmd") || !c["cmd"].is_string())
    throw Error(origin + ": a command is a JSON object with a \"cmd\" string");
  const std::string cmd = c["cmd"].get<std::string>();
  if (cmd == "undo" || cmd == "redo") {
    allow(c, origin, cmd, {});
    if (!(cmd == "undo" ? undo() : redo())) fail(origin, cmd, "nothing to " + cmd);
    return;
  }
  if (cmd == "bake") {
    allow(c, origin, cmd, {"out", "fps", "frames"});
    BakeRequest req;
    req.out_dir = text(need(c, "out", origin, cmd), origin, cmd, "out");
    if (req.out_dir.empty()) fail(origin, cmd, "'out' must name a folder");
    if (c.contains("fps")) {
      req.fps = number(c["fps"], origin, cmd, "fps");
      if (req.fps <= 0 || req.fps > 1000) fail(origin, cmd, "'fps' must be within (0, 1000]");
    }
    if (c.contains("frames")) {
      if (!c["frames"].is_number_integer() || c["frames"].get<long>() < 1 || c["frames"].get<long>() > 1000000)
        fail(origin, cmd, "'frames' must be an integer within [1, 1000000]");
      req.frames = c["frames"].get<int>();
    }
    if (on_bake) on_bake(scene_, req);
    return;
  }
  Scene next;
  if (cmd == "set_dof") next = set_dof(scene_, c, origin);
  else if (cmd == "add_key") next = add_key(scene_, c, origin);
  else if (cmd == "remove_key") next = remove_key(scene_, c, origin);
  else if (cmd == "move_key") next = move_key(scene_, c, origin);
  else if (cmd == "set_muscle") next = set_muscle(scene_, c, origin);
  else if (cmd == "sculpt") next = sculpt_cmd(scene_, c, origin);
  else if (cmd == "paint_fat" || cmd == "paint_tissue") next = paint_cmd(scene_, c, origin, cmd);
  else if (cmd == "add_pin") next = add_pin_cmd(scene_, c, origin);
  else if (cmd == "remove_pin") next = remove_pin_cmd(scene_, c, origin);
  else if (cmd == "set_sim") next = set_section_cmd(scene_, c, origin, cmd, "simulation");
  else if (cmd == "set_fat") next = set_section_cmd(scene_, c, origin, cmd, "fat");
  else if (cmd == "set_tissue") next = set_section_cmd(scene_, c, origin, cmd, "tissue");
  else if (cmd == "set_skin") next = set_section_cmd(scene_, c, origin, cmd, "skin");
  else if (cmd == "refine") next = refine_cmd(scene_, c, origin, progress);
  else if (cmd == "set_pose") next = set_pose_cmd(scene_, c, origin);
  else if (cmd == "add_joint") next = add_joint_cmd(scene_, c, origin);
  else if (cmd == "set_joint") next = set_joint_cmd(scene_, c, origin);
  else if (cmd == "remove_joint") next = remove_joint_cmd(scene_, c, origin);
  else if (cmd == "add_muscle") next = add_muscle_cmd(scene_, c, origin);
  else if (cmd == "remove_muscle") next = remove_muscle_cmd(scene_, c, origin);
  else
    throw Error(origin + ": unknown command '" + excerpt(cmd) +
                "' (expected add_joint, set_joint, remove_joint, set_dof, set_pose, add_key, move_key, remove_key, "
                "add_muscle, set_muscle, remove_muscle, sculpt, paint_fat, paint_tissue, add_pin, "
                "remove_pin, set_sim, set_fat, set_tissue, set_skin, refine, bake, undo, redo)");
  next.directory = scene_.directory;
  commit(revalidate(next, origin));
  scene_.directory = undo_.back().scene.directory;
}

void run_script(Document& doc, const std::string& text, const std::string& name) {
  std::vector<std::pair<int, std::string>> lines;
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    lines.emplace_back(n, line);
  }
  Document dry(doc.scene());  // everything is validated before any side effect
  dry.progress = doc.progress;
  std::vector<std::pair<Scene, BakeRequest>> bakes;
  dry.on_bake = [&](const Scene& s, const BakeRequest& r) { bakes.emplace_back(s, r); };
  for (const auto& [no, l] : lines) dry.apply(l, name + ":" + std::to_string(no));
  doc.absorb(std::move(dry));
  if (doc.on_bake)
    for (const auto& [s, r] : bakes) doc.on_bake(s, r);
}

void Document::absorb(Document&& done) {
  for (auto& s : done.undo_) {
    undo_bytes_ += s.bytes;
    undo_.push_back(std::move(s));
  }
  redo_ = std::move(done.redo_);
  scene_ = std::move(done.scene_);
  dropped_ += done.dropped_;
  trim_history();
}

}  // namespace leman::model
