// Scene JSON: every error names the file, the JSON path and what was expected (through
// document/json_node.h); a writer that emits every key in a fixed order. Reader and writer of
// each section stay together in this one file so that they cannot drift apart.
#include "document/scene_io.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "core/error.h"
#include "core/files.h"
#include "core/memory.h"
#include "implicit/sculpt.h"
#include "document/json_node.h"
#include "document/skin_layers.h"

namespace leman::model {
namespace {

using ojson = nlohmann::ordered_json;

constexpr double kHuge = 1e9;

// A number as a person writes it: 150, 0.9, 1e-05.
std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

// Optional number with default.
double opt_number(const Node& n, const char* key, double def, double lo, double hi,
                  const std::string& what) {
  return n.has(key) ? n[key].number(lo, hi, what) : def;
}

Joint read_joint(const Node& n, std::string& parent_name) {
  n.object({"name", "parent", "offset", "rest_rotation", "dofs", "translate"});
  Joint j;
  j.name = n["name"].string("a non-empty joint name");
  if (j.name.empty()) n["name"].fail("a non-empty joint name");
  parent_name = n.has("parent") ? n["parent"].string("a joint name or null") : "";
  j.offset = n.has("offset") ? n["offset"].vec3(-kHuge, kHuge, "[x, y, z] in metres") : Vec3::Zero();
  j.rest_rotation = n.has("rest_rotation")
                        ? n["rest_rotation"].vec3(-360, 360, "[rx, ry, rz] in degrees")
                        : Vec3::Zero();
  j.translate = n.has("translate") ? n["translate"].boolean() : false;
  if (n.has("dofs")) {
    const Node dofs = n["dofs"];
    const size_t count = dofs.array("DOF objects");
    if (count > 3) dofs.fail("at most 3 DOFs");
    std::set<char> axes;
    for (size_t i = 0; i < count; ++i) {
      const Node d = dofs.at(i);
      d.object({"axis", "min", "max"});
      Dof dof;
      const std::string axis = d["axis"].string("\"x\", \"y\" or \"z\"");
      if (axis != "x" && axis != "y" && axis != "z") d["axis"].fail("\"x\", \"y\" or \"z\"");
      dof.axis = axis[0];
      if (!axes.insert(dof.axis).second) d["axis"].fail_plain("axis '" + axis + "' is used twice");
      // Wide enough for a root that turns several times in a motion-capture take.
      dof.min_deg = opt_number(d, "min", -180, -7200, 7200, "a limit in degrees within [-7200, 7200]");
      dof.max_deg = opt_number(d, "max", 180, -7200, 7200, "a limit in degrees within [-7200, 7200]");
      if (dof.min_deg > dof.max_deg) d.fail_plain("min is greater than max");
      j.dofs.push_back(dof);
    }
  }
  return j;
}

// Orders joints parents-first, resolving parent names; rejects missing parents and cycles. Linear
// in the joints (a name index, one walk down the tree), so a chain of 100 000 joints loads at once.
Skeleton read_skeleton(const Node& n) {
  n.object({"joints"});
  const Node arr = n["joints"];
  const size_t count = arr.array("joint objects");
  if (count == 0) arr.fail("at least one joint");
  if (count > kMaxJoints) arr.fail("at most " + std::to_string(kMaxJoints) + " joints");
  std::vector<Joint> joints(count);
  std::vector<std::string> parents(count);
  std::unordered_map<std::string, size_t> index;
  index.reserve(count);
  for (size_t i = 0; i < count; ++i) {
    joints[i] = read_joint(arr.at(i), parents[i]);
    if (!index.emplace(joints[i].name, i).second)
      arr.at(i)["name"].fail_plain("joint name '" + excerpt(joints[i].name) + "' is used twice");
  }
  int roots = 0;
  size_t root = 0;
  std::vector<long> parent(count, -1);
  for (size_t i = 0; i < count; ++i) {
    if (parents[i].empty()) {
      ++roots;
      root = i;
      continue;
    }
    const auto it = index.find(parents[i]);
    if (it == index.end())
      arr.at(i)["parent"].fail_plain("parent joint '" + excerpt(parents[i]) + "' does not exist");
    parent[i] = long(it->second);
    if (joints[i].translate)
      arr.at(i)["translate"].fail_plain("only the root joint may translate");
  }
  if (roots != 1) arr.fail_plain("expected exactly one root joint (no parent), found " + std::to_string(roots));
  // Walk down from the root: a joint never reached hangs from a cycle (each has one parent, all
  // exist, only one has none). The order is the one of placing, pass after pass over the file,
  // every joint whose parent is placed: a joint goes in its parent's pass when it comes after
  // the parent in the file, else in the next one.
  std::vector<std::vector<size_t>> children(count);
  for (size_t i = 0; i < count; ++i)
    if (parent[i] >= 0) children[size_t(parent[i])].push_back(i);
  std::vector<long> pass(count, -1);
  std::vector<size_t> todo{root};
  pass[root] = 0;
  while (!todo.empty()) {
    const size_t j = todo.back();
    todo.pop_back();
    for (size_t c : children[j]) {
      pass[c] = pass[j] + (j > c ? 1 : 0);
      todo.push_back(c);
    }
  }
  for (size_t i = 0; i < count; ++i)
    if (pass[i] < 0)
      arr.at(i)["parent"].fail_plain("the parent chain of joint '" + excerpt(joints[i].name) + "' forms a cycle");
  std::vector<size_t> order(count);
  for (size_t i = 0; i < count; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return pass[a] < pass[b]; });
  std::vector<int> placed(count, -1);
  Skeleton s;
  s.joints.reserve(count);
  for (size_t i : order) {
    placed[i] = int(s.joints.size());
    s.joints.push_back(std::move(joints[i]));
    s.joints.back().parent = parent[i] < 0 ? -1 : placed[size_t(parent[i])];
  }
  s.validate();
  return s;
}

void read_superquadric(const Node& n, Muscle& m) {
  m.shape.axes = n["axes"].vec3(1e-4, 10, "[a1, a2, a3]: 3 semi-axes in metres, each in [0.0001, 10]");
  if (n.has("exponents")) {
    const Node e = n["exponents"];
    const std::string what = "[e1, e2]: 2 exponents, each in [" + num(implicit::kMinExponent) +
                             ", " + num(implicit::kMaxExponent) + "]";
    if (!e.raw().is_array() || e.raw().size() != 2) e.fail(what);
    m.shape.e1 = e.at(0).number(implicit::kMinExponent, implicit::kMaxExponent, what);
    m.shape.e2 = e.at(1).number(implicit::kMinExponent, implicit::kMaxExponent, what);
  }
}

void read_blobby(const Node& n, Muscle& m) {
  const Node keys = n["keys"];
  const size_t count = keys.array("soft-object keys");
  if (count == 0) keys.fail("at least one key");
  if (count > 4096) keys.fail("at most 4096 keys");
  m.blobby.keys.clear();
  for (size_t i = 0; i < count; ++i) {
    const Node k = keys.at(i);
    k.object({"centre", "radius", "weight"});
    implicit::BlobKey key;
    key.centre = k["centre"].vec3(-10, 10, "[x, y, z] in metres (muscle frame)");
    key.radius = k["radius"].number(1e-4, 10, "a radius of influence in metres within [0.0001, 10]");
    key.weight = k.has("weight") ? k["weight"].number(1e-3, 1e3, "a weight within [0.001, 1000]") : 1.0;
    m.blobby.keys.push_back(key);
  }
  m.blobby.threshold = opt_number(n, "threshold", 0.5, 1e-3, 0.999, "a threshold within [0.001, 0.999]");
  bool any = false;
  for (const auto& k : m.blobby.keys) any = any || k.weight > m.blobby.threshold;
  if (!any)
    (n.has("threshold") ? n["threshold"] : n).fail_plain("no key's weight exceeds the threshold " + num(m.blobby.threshold) +
                              ": the soft object would be empty");
}

// Files a scene names live in its folder (or below it): a scene cannot make LEMAN read or
// overwrite files elsewhere.
bool inside_scene_folder(const std::string& rel) {
  if (rel.empty() || rel[0] == '/') return false;
  size_t start = 0;
  while (start <= rel.size()) {
    const size_t slash = std::min(rel.find('/', start), rel.size());
    if (rel.compare(start, slash - start, "..") == 0 && slash - start == 2) return false;
    start = slash + 1;
  }
  return true;
}

const char* const kInsideFolder = "a file inside the scene's folder (a relative path without '..')";

Muscle read_muscle(const Node& n) {
  const std::string kind = n.has("kind") ? n["kind"].string("\"superquadric\" or \"blobby\"") : "superquadric";
  if (kind != "superquadric" && kind != "blobby") n["kind"].fail("\"superquadric\" or \"blobby\"");
  Muscle m;
  if (kind == "superquadric") {
    n.object({"name", "kind", "link", "axes", "exponents", "position", "rotation", "span", "sculpt", "sculpt_digest"});
    m.kind = MuscleKind::superquadric;
  } else {
    n.object({"name", "kind", "link", "keys", "threshold", "position", "rotation", "span", "sculpt", "sculpt_digest"});
    m.kind = MuscleKind::blobby;
  }
  m.name = n["name"].string("a muscle name");
  if (m.name.empty()) n["name"].fail("a non-empty muscle name");
  m.link = n["link"].string("the name of the joint carrying the muscle");
  if (m.kind == MuscleKind::superquadric) read_superquadric(n, m);
  else read_blobby(n, m);
  m.position = n.has("position") ? n["position"].vec3(-kHuge, kHuge, "[x, y, z] in metres") : Vec3::Zero();
  m.rotation = n.has("rotation") ? n["rotation"].vec3(-360, 360, "[rx, ry, rz] in degrees") : Vec3::Zero();
  if (n.has("span")) {
    const Node sp = n["span"];
    sp.object({"origin", "insertion_link", "insertion", "activation"});
    Span span;
    span.origin = sp["origin"].vec3(-kHuge, kHuge, "[x, y, z] in metres (the muscle's link frame)");
    span.insertion_link = sp["insertion_link"].string("the name of the joint the muscle inserts on");
    span.insertion = sp["insertion"].vec3(-kHuge, kHuge, "[x, y, z] in metres (the insertion link's frame)");
    span.activation = opt_number(sp, "activation", 0, 0, 1, "an activation within [0, 1]");
    m.span = span;
  }
  if (n.has("sculpt")) {
    m.sculpt_file = n["sculpt"].string("the .vdb file holding the sculpted level set");
    if (m.sculpt_file.empty()) n["sculpt"].fail("a .vdb file name");
    if (!inside_scene_folder(m.sculpt_file)) n["sculpt"].fail(kInsideFolder);
    if (n.has("sculpt_digest")) {
      m.sculpt_digest = n["sculpt_digest"].string("the digest LEMAN recorded of the .vdb file");
      if (m.sculpt_digest.rfind("fnv1a64:", 0) != 0) n["sculpt_digest"].fail("\"fnv1a64:<hex>:<bytes>\"");
    }
  }
  return m;
}

void read_implicit(const Node& n, ImplicitSettings& s) {
  n.object({"voxel_size"});
  s.voxel_size = opt_number(n, "voxel_size", s.voxel_size, 1e-4, 1.0,
                            "a voxel size in metres within [0.0001, 1]");
}

void read_skin(const Node& n, SkinSettings& s) {
  n.object({"source", "mesh", "edge_length", "remesh"});
  if (n.has("source")) {
    s.source = n["source"].string("\"generate\", \"mesh\" or \"layers\"");
    if (s.source != "generate" && s.source != "mesh" && s.source != "layers")
      n["source"].fail("\"generate\", \"mesh\" or \"layers\"");
  }
  if (n.has("mesh")) {
    s.mesh = n["mesh"].string("a mesh file path (OBJ or PLY)");
    if (!s.mesh.empty() && !inside_scene_folder(s.mesh)) n["mesh"].fail(kInsideFolder);
  }
  if (s.source == "mesh" && s.mesh.empty()) n.fail_plain("source \"mesh\" needs a \"mesh\" path");
  s.edge_length = opt_number(n, "edge_length", s.edge_length, 1e-4, 1.0,
                             "an edge length in metres within [0.0001, 1]");
  if (n.has("remesh")) s.remesh = n["remesh"].boolean();
}

void read_fat(const Node& n, FatSettings& s) {
  n.object({"thickness"});
  s.thickness = opt_number(n, "thickness", s.thickness, 0, 0.5, "a thickness in metres within [0, 0.5]");
}

void read_tissue(const Node& n, TissueSettings& s) {
  n.object({"stiffness", "damping", "joint_blend", "joint_gap"});
  s.stiffness = opt_number(n, "stiffness", s.stiffness, 0, 1e9, "a stiffness (N/m per m^2) within [0, 1e9]");
  s.damping = opt_number(n, "damping", s.damping, 0, 1e7, "a damping (N s/m per m^2) within [0, 1e7]");
  s.joint_blend = opt_number(n, "joint_blend", s.joint_blend, 0, 0.5, "a fraction of the shorter bone within [0, 0.5]");
  s.joint_gap = opt_number(n, "joint_gap", s.joint_gap, 0, 0.5, "a fraction of the distance to the joint within [0, 0.5]");
}

void read_simulation(const Node& n, SimSettings& s) {
  n.object({"fps", "substeps", "iterations", "density", "stretch", "bend", "tension", "damping",
            "friction", "gravity", "settle_steps", "self_collision", "self_thickness", "strain_limit"});
  s.fps = opt_number(n, "fps", s.fps, 1, 1000, "frames per second within [1, 1000]");
  if (n.has("substeps")) s.substeps = n["substeps"].integer(1, 100, "an integer within [1, 100]");
  if (n.has("iterations")) s.iterations = n["iterations"].integer(1, 200, "an integer within [1, 200]");
  s.density = opt_number(n, "density", s.density, 1e-3, 1e4, "a surface density (kg/m^2) within [0.001, 10000]");
  s.stretch = opt_number(n, "stretch", s.stretch, 0, 1e8, "a stiffness (N/m) within [0, 1e8]");
  s.bend = opt_number(n, "bend", s.bend, 0, 1e8, "a stiffness (N/m) within [0, 1e8]");
  s.tension = opt_number(n, "tension", s.tension, 0, 0.5, "a rest-length shrink within [0, 0.5]");
  s.damping = opt_number(n, "damping", s.damping, 0, 1e4, "a damping rate (1/s) within [0, 10000]");
  s.friction = opt_number(n, "friction", s.friction, 0, 1, "a friction within [0, 1]");
  if (n.has("gravity")) s.gravity = n["gravity"].vec3(-1e3, 1e3, "[gx, gy, gz] in m/s^2");
  if (n.has("settle_steps")) s.settle_steps = n["settle_steps"].integer(0, 100000, "an integer within [0, 100000]");
  if (n.has("self_collision")) s.self_collision = n["self_collision"].boolean();
  s.self_thickness = opt_number(n, "self_thickness", s.self_thickness, 0, 0.05, "a thickness (m) within [0, 0.05]");
  s.strain_limit = opt_number(n, "strain_limit", s.strain_limit, 0, 10, "0 (off) or a stretch ratio within [1.05, 10]");
  if (s.strain_limit != 0 && s.strain_limit < 1.05) n["strain_limit"].fail("0 (off) or a stretch ratio within [1.05, 10]");
}

// Joint name -> DOF values, checked against the skeleton (count and limits). The messages are
// only built for a value that is wrong: a long animation reads millions of these.
std::map<std::string, std::vector<double>> read_joint_values(const Node& n, const Skeleton& sk) {
  if (!n.raw().is_object()) n.fail("an object mapping joint names to DOF values");
  std::map<std::string, std::vector<double>> out;
  n.each([&](const std::string& key, const Node& v) {
    const int j = sk.find(key);
    if (j < 0) v.fail_plain("joint '" + excerpt(key) + "' does not exist");
    const auto& dofs = sk.joints[size_t(j)].dofs;
    if (!v.raw().is_array() || v.raw().size() != dofs.size()) {
      std::string axes;
      for (const auto& d : dofs) axes += std::string(axes.empty() ? "" : ", ") + d.axis;
      v.fail(std::to_string(dofs.size()) + " DOF values in degrees (" + (axes.empty() ? "none" : axes) + ")");
    }
    std::vector<double> vals(dofs.size());
    for (size_t d = 0; d < dofs.size(); ++d) {
      const json& e = v.raw()[d];
      const double x = e.is_number() ? e.get<double>() : NAN;
      if (!(x >= dofs[d].min_deg && x <= dofs[d].max_deg))
        v.at(d).fail("a value within the limits [" + num(dofs[d].min_deg) + ", " + num(dofs[d].max_deg) +
                     "] degrees");
      vals[d] = x;
    }
    out.emplace_hint(out.end(), key, std::move(vals));
  });
  return out;
}

// Spanning muscles by name, for the keys' activations.
using MuscleIndex = std::unordered_map<std::string, const Muscle*>;

KeyPosture read_key(const Node& n, const Skeleton& sk, const MuscleIndex& muscles) {
  n.object({"time", "joints", "root", "activations", "tension", "continuity", "bias", "ease_in",
            "ease_out"});
  KeyPosture k;
  k.time = n["time"].number(0, 1e6, "a time in seconds within [0, 1e6]");
  if (n.has("joints")) k.joints = read_joint_values(n["joints"], sk);
  if (n.has("root")) k.root = n["root"].vec3(-kHuge, kHuge, "[x, y, z] in metres");
  if (n.has("activations")) {
    const Node a = n["activations"];
    if (!a.raw().is_object()) a.fail("an object mapping spanning muscle names to activations");
    a.each([&](const std::string& name, const Node& v) {
      const auto it = muscles.find(name);
      if (it == muscles.end()) v.fail_plain("muscle '" + excerpt(name) + "' does not exist");
      if (!it->second->span)
        v.fail_plain("muscle '" + excerpt(name) + "' does not span a joint, so it has no activation");
      k.activations[name] = v.number(0, 1, "an activation within [0, 1]");
    });
  }
  const std::string tcb = "a value within [-1, 1]";
  k.tension = opt_number(n, "tension", 0, -1, 1, tcb);
  k.continuity = opt_number(n, "continuity", 0, -1, 1, tcb);
  k.bias = opt_number(n, "bias", 0, -1, 1, tcb);
  k.ease_in = opt_number(n, "ease_in", 0, 0, 1, "a fraction within [0, 1]");
  k.ease_out = opt_number(n, "ease_out", 0, 0, 1, "a fraction within [0, 1]");
  return k;
}

Animation read_animation(const Node& n, const Skeleton& sk, const std::vector<Muscle>& muscles) {
  n.object({"keys"});
  Animation a;
  if (!n.has("keys")) return a;
  const Node keys = n["keys"];
  const size_t count = keys.array("key postures");
  if (count > kMaxKeys) keys.fail("at most " + std::to_string(kMaxKeys) + " keys");
  // What the keys will take, from the document's own sizes, before any is made.
  double bytes = 0;
  for (const json& k : keys.raw()) {
    bytes += sizeof(KeyPosture);
    if (!k.is_object()) continue;
    for (const char* part : {"joints", "activations"}) {
      const auto it = k.find(part);
      if (it == k.end() || !it->is_object()) continue;
      for (const auto& [name, v] : it->items()) bytes += 150 + double(name.size()) + 8 * double(v.is_array() ? v.size() : 1);
    }
  }
  check_memory(bytes, keys.path() + ": " + std::to_string(count) + " key postures", "use fewer keys", 0.25);
  MuscleIndex by_name;
  for (const auto& m : muscles) by_name.emplace(m.name, &m);
  a.keys.reserve(count);
  for (size_t i = 0; i < count; ++i) a.keys.push_back(read_key(keys.at(i), sk, by_name));
  for (size_t i = 1; i < count; ++i)
    if (a.keys[i].time <= a.keys[i - 1].time)
      keys.at(i)["time"].fail("a time later than the previous key's (" + num(a.keys[i - 1].time) +
                              " s)");
  return a;
}

Pose read_pose(const Node& n, const Skeleton& sk) {
  n.object({"joints", "root"});
  Pose p = sk.rest_pose();
  if (n.has("joints")) {
    const auto vals = read_joint_values(n["joints"], sk);
    std::vector<int> offset(sk.joints.size());  // each joint's first DOF, in one pass
    for (size_t j = 0, o = 0; j < sk.joints.size(); o += sk.joints[j].dofs.size(), ++j) offset[j] = int(o);
    for (const auto& [name, v] : vals) {
      const int off = offset[size_t(sk.find(name))];
      for (size_t d = 0; d < v.size(); ++d) p.dofs[off + long(d)] = v[d];
    }
  }
  if (n.has("root")) p.root = n["root"].vec3(-kHuge, kHuge, "[x, y, z] in metres");
  return p;
}

PaintStroke read_stroke(const Node& n) {
  n.object({"mode", "centre", "path", "radius", "amount", "falloff", "symmetry"});
  PaintStroke p;
  p.mode = n["mode"].string("\"add\", \"subtract\" or \"smooth\"");
  if (p.mode != "add" && p.mode != "subtract" && p.mode != "smooth")
    n["mode"].fail("\"add\", \"subtract\" or \"smooth\"");
  if (n.has("centre") == n.has("path")) n.fail_plain("give either 'centre' or 'path'");
  if (n.has("path")) {
    const Node path = n["path"];
    const size_t count = path.array("[x, y, z] points in metres (rest pose)");
    if (count == 0 || count > kMaxStrokePoints)
      path.fail("1 to " + std::to_string(kMaxStrokePoints) + " [x, y, z] points in metres (rest pose)");
    p.path.reserve(count);
    for (size_t i = 0; i < count; ++i) p.path.push_back(path.at(i).vec3(-kHuge, kHuge, "[x, y, z] in metres (rest pose)"));
    p.centre = p.path.front();
  } else {
    p.centre = n["centre"].vec3(-kHuge, kHuge, "[x, y, z] in metres (rest pose)");
  }
  p.radius = n["radius"].number(1e-5, 10, "a radius in metres within [0.00001, 10]");
  p.amount = p.mode == "smooth" ? n["amount"].number(0, 1, "a blend within [0, 1]")
                                : n["amount"].number(0, 1e9, "a non-negative amount");
  if (n.has("falloff")) {
    const char* what = "\"smooth\", \"sphere\", \"sharp\" or \"constant\"";
    p.falloff = n["falloff"].string(what);
    if (p.falloff != "smooth" && p.falloff != "sphere" && p.falloff != "sharp" && p.falloff != "constant")
      n["falloff"].fail(what);
  }
  if (n.has("symmetry")) {
    const Node sym = n["symmetry"];
    const size_t count = sym.array("planes \"x\", \"y\", \"z\"");
    for (size_t i = 0; i < count; ++i) {
      const std::string axis = sym.at(i).string("\"x\", \"y\" or \"z\"");
      bool* flag = axis == "x" ? &p.mirror_x : axis == "y" ? &p.mirror_y : axis == "z" ? &p.mirror_z : nullptr;
      if (!flag) sym.at(i).fail("\"x\", \"y\" or \"z\"");
      if (*flag) sym.at(i).fail_plain("the plane '" + axis + "' is named twice");
      *flag = true;
    }
  }
  return p;
}

ojson vec_json(const Vec3& v) { return ojson::array({v.x(), v.y(), v.z()}); }

// A paint stroke as the file holds it: the keys a one-dab stroke had always, and the path, the
// falloff and the symmetry only where they are not the defaults.
ojson stroke_json(const PaintStroke& p) {
  ojson o = {{"mode", p.mode}};
  if (p.path.empty()) {
    o["centre"] = vec_json(p.centre);
  } else {
    ojson path = ojson::array();
    for (const Vec3& q : p.path) path.push_back(vec_json(q));
    o["path"] = path;
  }
  o["radius"] = p.radius;
  o["amount"] = p.amount;
  if (p.falloff != "smooth") o["falloff"] = p.falloff;
  ojson sym = ojson::array();
  if (p.mirror_x) sym.push_back("x");
  if (p.mirror_y) sym.push_back("y");
  if (p.mirror_z) sym.push_back("z");
  if (!sym.empty()) o["symmetry"] = sym;
  return o;
}

// Appends `key` to an ordered object unless it is there already. ordered_json's operator[]
// searches the object linearly, which made writing a key over 100 000 joints quadratic; a set of
// the keys taken keeps it linear.
template <class Value>
void append_key(ojson& o, std::unordered_set<std::string>& taken, const std::string& key, const Value& v) {
  if (!taken.insert(key).second) return;
  o.get_ref<ojson::object_t&>().emplace_back(key, ojson(v));
}

ojson joint_values_json(const std::map<std::string, std::vector<double>>& m,
                        const Skeleton& sk) {
  ojson o = ojson::object();
  std::unordered_set<std::string> taken;
  for (const auto& j : sk.joints) {  // skeleton order, for readable files
    auto it = m.find(j.name);
    if (it != m.end()) append_key(o, taken, j.name, it->second);
  }
  return o;
}

ojson section_json(const Scene& s, const std::string& section) {
  ojson o = ojson::object();
  if (section == "implicit") {
    o["voxel_size"] = s.implicit.voxel_size;
  } else if (section == "skin") {
    o["source"] = s.skin.source;
    if (!s.skin.mesh.empty()) o["mesh"] = s.skin.mesh;
    o["edge_length"] = s.skin.edge_length;
    o["remesh"] = s.skin.remesh;
  } else if (section == "fat") {
    o["thickness"] = s.fat.thickness;
  } else if (section == "tissue") {
    o["stiffness"] = s.tissue.stiffness;
    o["damping"] = s.tissue.damping;
    o["joint_blend"] = s.tissue.joint_blend;
    o["joint_gap"] = s.tissue.joint_gap;
  } else if (section == "simulation") {
    const SimSettings& m = s.simulation;
    o["fps"] = m.fps;
    o["substeps"] = m.substeps;
    o["iterations"] = m.iterations;
    o["density"] = m.density;
    o["stretch"] = m.stretch;
    o["bend"] = m.bend;
    o["tension"] = m.tension;
    o["damping"] = m.damping;
    o["friction"] = m.friction;
    o["gravity"] = vec_json(m.gravity);
    o["settle_steps"] = m.settle_steps;
    o["self_collision"] = m.self_collision;
    o["self_thickness"] = m.self_thickness;
    o["strain_limit"] = m.strain_limit;
  } else {
    throw Error("unknown scene section '" + section +
                "' (expected implicit, skin, fat, tissue or simulation)");
  }
  return o;
}

void read_section(const Node& n, const std::string& section, Scene& s) {
  if (section == "implicit") read_implicit(n, s.implicit);
  else if (section == "skin") read_skin(n, s.skin);
  else if (section == "fat") read_fat(n, s.fat);
  else if (section == "tissue") read_tissue(n, s.tissue);
  else if (section == "simulation") read_simulation(n, s.simulation);
  else throw Error("unknown scene section '" + section + "'");
}

const char* const kSections[] = {"implicit", "skin", "fat", "tissue", "simulation"};

}  // namespace

void validate_scene(const Scene& s, const std::string& name) {
  s.skeleton.validate();
  std::set<std::string> names;
  for (size_t i = 0; i < s.muscles.size(); ++i) {
    const std::string where = name + ": muscles[" + std::to_string(i) + "]";
    check(names.insert(s.muscles[i].name).second,
          where + ".name: muscle name '" + excerpt(s.muscles[i].name) + "' is used twice");
    check(s.skeleton.find(s.muscles[i].link) >= 0,
          where + ".link: joint '" + excerpt(s.muscles[i].link) + "' does not exist");
    if (s.muscles[i].span)
      check(s.skeleton.find(s.muscles[i].span->insertion_link) >= 0 &&
                s.muscles[i].span->insertion_link != s.muscles[i].link,
            where + ".span.insertion_link: joint '" + excerpt(s.muscles[i].span->insertion_link) +
                "' does not exist or is the muscle's own link");
  }
  for (size_t i = 0; i < s.pins.size(); ++i)
    check(s.skeleton.find(s.pins[i].joint) >= 0, name + ": pins[" + std::to_string(i) +
                                                     "].joint: joint '" + excerpt(s.pins[i].joint) +
                                                     "' does not exist");
  check(s.pose.dofs.size() == s.skeleton.dof_count(), name + ": pose: wrong DOF count");
}

namespace {

// The muscles, each checked against the skeleton, their sculpts read from their sidecars.
void read_muscles(const Node& arr, Scene& s, const std::string& directory, bool read_sidecars) {
  const size_t count = arr.array("muscle objects");
  if (count > kMaxMuscles) arr.fail("at most " + std::to_string(kMaxMuscles) + " muscles");
  std::unordered_set<std::string> names;
  std::map<std::string, std::map<std::string, implicit::LevelSet>> sidecars;
  for (size_t i = 0; i < count; ++i) {
    s.muscles.push_back(read_muscle(arr.at(i)));
    Muscle& m = s.muscles.back();
    if (s.skeleton.find(m.link) < 0) arr.at(i)["link"].fail_plain("joint '" + excerpt(m.link) + "' does not exist");
    if (const auto& sp = m.span) {
      const Node spn = arr.at(i)["span"];
      if (s.skeleton.find(sp->insertion_link) < 0)
        spn["insertion_link"].fail_plain("joint '" + excerpt(sp->insertion_link) + "' does not exist");
      if (sp->insertion_link == m.link)
        spn["insertion_link"].fail_plain("a spanning muscle must insert on another link than its own ('" +
                                         excerpt(sp->insertion_link) + "')");
    }
    if (!names.insert(m.name).second)
      arr.at(i)["name"].fail_plain("muscle name '" + excerpt(m.name) + "' is used twice");
    if (m.sculpt_file.empty() || !read_sidecars) continue;
    std::string file = m.sculpt_file;
    try {
      file = find_asset(directory, m.sculpt_file);  // refused when it leads out of the folder
      if (!sidecars.count(file)) {
        // OpenVDB trusts the sizes inside a .vdb: a damaged file could make it allocate
        // without bound. A sidecar that is not the one the scene recorded never reaches it;
        // the bytes checked are the bytes read.
        const std::string bytes = read_file(file);
        if (!m.sculpt_digest.empty()) {
          const std::string found = content_digest(bytes);
          check(found == m.sculpt_digest, file + ": is not the sidecar this scene was saved with (recorded " +
                                              excerpt(m.sculpt_digest) + ", found " + found +
                                              "): it was changed or damaged");
        }
        sidecars[file] = implicit::parse_vdb(bytes, file);
      }
    } catch (const Error& e) {
      arr.at(i)["sculpt"].fail_plain(e.what());
    }
    const auto& sets = sidecars[file];
    auto it = sets.find(m.name);
    if (it == sets.end())
      arr.at(i)["sculpt"].fail_plain(file + " holds no level set named '" + excerpt(m.name) + "'");
    m.sculpted = std::make_shared<const implicit::LevelSet>(it->second);
  }
}

void read_pins(const Node& arr, Scene& s) {
  const size_t count = arr.array("pin regions");
  if (count > kMaxPins) arr.fail("at most " + std::to_string(kMaxPins) + " pin regions");
  for (size_t i = 0; i < count; ++i) {
    const Node p = arr.at(i);
    p.object({"joint", "radius"});
    PinRegion r;
    r.joint = p["joint"].string("a joint name");
    if (s.skeleton.find(r.joint) < 0) p["joint"].fail_plain("joint '" + excerpt(r.joint) + "' does not exist");
    r.radius = p["radius"].number(0, 10, "a radius in metres within [0, 10]");
    s.pins.push_back(r);
  }
}

void read_strokes(const Node& arr, std::vector<PaintStroke>& out, bool fat, size_t& points) {
  const size_t count = arr.array("paint strokes");
  if (count > kMaxStrokes) arr.fail("at most " + std::to_string(kMaxStrokes) + " strokes");
  for (size_t i = 0; i < count; ++i) {
    out.push_back(read_stroke(arr.at(i)));
    points += out.back().path.size();
    if (points > kMaxPaintPoints)
      arr.at(i)["path"].fail_plain("the paint strokes' paths have more than " + std::to_string(kMaxPaintPoints) +
                                   " points together");
    if (fat && out.back().mode != "smooth" && out.back().amount > 0.5)
      arr.at(i)["amount"].fail("a fat thickness in metres within [0, 0.5]");
  }
}

}  // namespace

Scene parse_scene_json(const json& doc, const std::string& name, const std::string& directory,
                       bool read_sidecars) {
  const Node root(doc, "", name);
  root.object({"leman_scene", "name", "skeleton", "muscles", "implicit", "skin", "fat", "tissue",
               "pins", "fat_paint", "tissue_paint", "animation", "simulation", "pose"});
  const int version = root["leman_scene"].integer(1, 1000000, "the format version number");
  if (version != kSceneVersion)
    root["leman_scene"].fail_plain("version " + std::to_string(version) +
                                   " is not supported (this LEMAN reads version " +
                                   std::to_string(kSceneVersion) + ")");
  Scene s;
  s.directory = directory;
  if (root.has("name")) s.name = root["name"].string("a scene name");
  s.skeleton = read_skeleton(root["skeleton"]);
  if (root.has("muscles")) read_muscles(root["muscles"], s, directory, read_sidecars);
  for (const char* sec : kSections)
    if (root.has(sec)) read_section(root[sec], sec, s);
  if (root.has("pins")) read_pins(root["pins"], s);
  size_t paint_points = 0;
  if (root.has("fat_paint")) read_strokes(root["fat_paint"], s.fat_paint, true, paint_points);
  if (root.has("tissue_paint")) read_strokes(root["tissue_paint"], s.tissue_paint, false, paint_points);
  if (root.has("animation")) s.animation = read_animation(root["animation"], s.skeleton, s.muscles);
  s.pose = root.has("pose") ? read_pose(root["pose"], s.skeleton) : s.skeleton.rest_pose();
  validate_scene(s, name);
  if (s.skin.source == "layers" && read_sidecars) {
    const Node skin = root["skin"];
    if (s.skin.mesh.empty()) skin.fail_plain("source \"layers\" needs a \"mesh\" PLY file holding them");
    try {
      s.skin_layers = std::make_shared<const SkinRest>(
          read_skin_layers(find_asset(directory, s.skin.mesh), s.skeleton));
    } catch (const Error& e) {
      skin["mesh"].fail_plain(e.what());
    }
  }
  return s;
}

Scene parse_scene(const std::string& text, const std::string& name, const std::string& directory,
                  bool read_sidecars) {
  return parse_scene_json(parse_json(text, name), name, directory, read_sidecars);
}

Scene load_scene(const std::string& path) {
  Scene s = parse_scene(read_file(path, kMaxJsonBytes), path, parent_dir(path));
  s.file = path;
  return s;
}

std::string scene_to_json(const Scene& s) {
  ojson o;
  o["leman_scene"] = kSceneVersion;
  o["name"] = s.name;
  ojson joints = ojson::array();
  for (const auto& j : s.skeleton.joints) {
    ojson jj;
    jj["name"] = j.name;
    jj["parent"] = j.parent < 0 ? ojson(nullptr) : ojson(s.skeleton.joints[size_t(j.parent)].name);
    jj["offset"] = vec_json(j.offset);
    jj["rest_rotation"] = vec_json(j.rest_rotation);
    ojson dofs = ojson::array();
    for (const auto& d : j.dofs)
      dofs.push_back({{"axis", std::string(1, d.axis)}, {"min", d.min_deg}, {"max", d.max_deg}});
    jj["dofs"] = dofs;
    jj["translate"] = j.translate;
    joints.push_back(jj);
  }
  o["skeleton"] = {{"joints", joints}};
  ojson muscles = ojson::array();
  for (const auto& m : s.muscles) {
    ojson mm;
    mm["name"] = m.name;
    mm["link"] = m.link;
    if (m.kind == MuscleKind::superquadric) {
      mm["kind"] = "superquadric";
      mm["axes"] = vec_json(m.shape.axes);
      mm["exponents"] = {m.shape.e1, m.shape.e2};
    } else {
      mm["kind"] = "blobby";
      ojson keys = ojson::array();
      for (const auto& k : m.blobby.keys)
        keys.push_back({{"centre", vec_json(k.centre)}, {"radius", k.radius}, {"weight", k.weight}});
      mm["keys"] = keys;
      mm["threshold"] = m.blobby.threshold;
    }
    mm["position"] = vec_json(m.position);
    mm["rotation"] = vec_json(m.rotation);
    if (!m.sculpt_file.empty()) mm["sculpt"] = m.sculpt_file;
    if (!m.sculpt_file.empty() && !m.sculpt_digest.empty()) mm["sculpt_digest"] = m.sculpt_digest;
    if (m.span)
      mm["span"] = {{"origin", vec_json(m.span->origin)},
                    {"insertion_link", m.span->insertion_link},
                    {"insertion", vec_json(m.span->insertion)},
                    {"activation", m.span->activation}};
    muscles.push_back(mm);
  }
  o["muscles"] = muscles;
  for (const char* sec : kSections) o[sec] = section_json(s, sec);
  ojson pins = ojson::array();
  for (const auto& p : s.pins) pins.push_back({{"joint", p.joint}, {"radius", p.radius}});
  o["pins"] = pins;
  for (const char* key : {"fat_paint", "tissue_paint"}) {
    ojson arr = ojson::array();
    for (const auto& p : std::string(key) == "fat_paint" ? s.fat_paint : s.tissue_paint)
      arr.push_back(stroke_json(p));
    o[key] = arr;
  }
  ojson keys = ojson::array();
  for (const auto& k : s.animation.keys) {
    ojson kk;
    kk["time"] = k.time;
    kk["joints"] = joint_values_json(k.joints, s.skeleton);
    if (k.root) kk["root"] = vec_json(*k.root);
    if (!k.activations.empty()) {
      ojson acts = ojson::object();
      std::unordered_set<std::string> taken;
      for (const auto& m : s.muscles) {  // muscle order, for readable files
        auto it = k.activations.find(m.name);
        if (it != k.activations.end()) append_key(acts, taken, m.name, it->second);
      }
      kk["activations"] = acts;
    }
    kk["tension"] = k.tension;
    kk["continuity"] = k.continuity;
    kk["bias"] = k.bias;
    kk["ease_in"] = k.ease_in;
    kk["ease_out"] = k.ease_out;
    keys.push_back(kk);
  }
  o["animation"] = {{"keys", keys}};
  std::map<std::string, std::vector<double>> pose;
  for (size_t j = 0, off = 0; j < s.skeleton.joints.size(); off += s.skeleton.joints[j].dofs.size(), ++j) {
    const auto& jt = s.skeleton.joints[j];
    if (jt.dofs.empty()) continue;
    std::vector<double> v;
    for (size_t d = 0; d < jt.dofs.size(); ++d) v.push_back(s.pose.dofs[off + long(d)]);
    pose[jt.name] = v;
  }
  o["pose"] = {{"joints", joint_values_json(pose, s.skeleton)}, {"root", vec_json(s.pose.root)}};
  return o.dump(2) + "\n";
}

namespace {

// The name a scene's sidecars start with: its file name without the folder and ".json".
std::string scene_stem(const std::string& path) {
  std::string stem = path.substr(path.find_last_of('/') == std::string::npos ? 0 : path.find_last_of('/') + 1);
  if (stem.size() > 5 && stem.substr(stem.size() - 5) == ".json") stem.resize(stem.size() - 5);
  return stem;
}

}  // namespace

void remove_saved_scene(const std::string& path) {
  if (path.empty()) return;
  const std::string dir = parent_dir(path), stem = scene_stem(path);
  for (const std::string& f : {path, path + ".bak", join_path(dir, stem + ".sculpt.vdb"),
                               join_path(dir, stem + ".skin.ply")})
    std::remove(f.c_str());
}

void save_scene(const std::string& path, const Scene& scene) {
  check_write_target(path);  // before anything is written: no sidecar is left for a scene not saved
  Scene s = scene;
  std::map<std::string, implicit::LevelSet> sculpts;
  const std::string stem = scene_stem(path);
  const std::string sidecar = stem + ".sculpt.vdb";
  for (auto& m : s.muscles) {
    if (!m.sculpted) {
      m.sculpt_file.clear();
      continue;
    }
    m.sculpt_file = sidecar;
    sculpts[m.name] = *m.sculpted;
  }
  // Every file is staged (written beside its target and flushed) before any replaces its
  // target; then the sidecars go first, so a scene file never names a sidecar that is not there
  // yet. A failure on the way leaves every file as it was and nothing new behind.
  FileSet files;
  if (!sculpts.empty()) {
    const std::string file = join_path(parent_dir(path), sidecar);
    const std::string bytes = implicit::vdb_bytes(sculpts, file);
    files.add(file, bytes);
    const std::string digest = content_digest(bytes);
    for (auto& m : s.muscles)
      if (m.sculpted) m.sculpt_digest = digest;
  }
  if (s.skin.source == "layers") {
    check(s.skin_layers != nullptr, path + ": skin.source \"layers\": the skin layers were not loaded");
    s.skin.mesh = stem + ".skin.ply";
    files.add(join_path(parent_dir(path), s.skin.mesh), mesh::ply_bytes(skin_layers_ply(*s.skin_layers, s.skeleton)));
  }
  files.add(path, scene_to_json(s), true);  // the previous version stays as .bak
  files.commit();
}

void set_section(Scene& scene, const std::string& section, const std::string& json_object,
                 const std::string& origin) {
  const json patch = parse_json(json_object, origin);
  json merged = json::parse(section_json(scene, section).dump());
  if (!patch.is_object()) throw Error(origin + ": " + section + ": expected an object of settings");
  for (auto it = patch.begin(); it != patch.end(); ++it) merged[it.key()] = *it;
  Scene copy = scene;
  read_section(Node(merged, section, origin), section, copy);
  // Layers are a file of their own, read with the scene: a scene without them cannot switch to
  // them (it could not be built, nor saved, nor autosaved).
  if (section == "skin" && copy.skin.source == "layers" && !copy.skin_layers)
    throw Error(origin + ": skin.source: \"layers\" needs the skin's own layers, which this scene does not "
                "have (a refined scene, or one saved with them, has them); use \"generate\" or \"mesh\"");
  validate_scene(copy, origin);
  scene = std::move(copy);
}

}  // namespace leman::model
