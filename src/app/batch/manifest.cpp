#include "app/batch/manifest.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <set>

#include "app/batch/process.h"
#include "core/error.h"
#include "core/files.h"
#include "document/json_node.h"
#include "formats/bvh.h"

namespace leman::app {
namespace {

using model::Node;

const std::set<std::string> kFormats{"obj", "ply", "glb", "pc2"};

// A shot's folder name: no separators, nothing hidden, nothing a shell or sbatch would split.
bool valid_name(const std::string& s) {
  if (s.empty() || s.size() > 80 || !std::isalnum(static_cast<unsigned char>(s[0]))) return false;
  for (unsigned char c : s)
    if (!std::isalnum(c) && c != '_' && c != '-' && c != '.') return false;
  return true;
}

std::string resolve(const std::string& dir, const std::string& rel) {
  return absolute_path(join_path(dir, rel));
}

void read_frames(Shot& shot, const Node& n) {
  if (n.raw().is_number_integer()) {
    shot.first = 0;
    shot.frames =
        n.integer(1, 1000000, "a frame count within [1, 1000000] or a range [first, last]");
    return;
  }
  const char* what =
      "a frame count or a range [first, last] of frames (0 <= first <= last <= 1000000)";
  if (!n.raw().is_array() || n.raw().size() != 2) n.fail(what);
  const int first = n.at(0).integer(0, 1000000, what);
  const int last = n.at(1).integer(0, 1000000, what);
  if (last < first) n.fail(what);
  shot.first = first;
  shot.frames = last - first + 1;
}

void read_motion(Shot& shot, const Node& n, const std::string& dir, const std::string& label) {
  n.object({"bvh", "map"});
  ShotMotion m;
  m.bvh = resolve(dir, n["bvh"].string("the path of a BVH file"));
  const Node map = n["map"];
  if (map.raw().is_string()) {
    // A map file: its own errors name it, and the shot's key says where it was named.
    const std::string file = resolve(dir, map.string("a map file or object"));
    try {
      m.map = model::parse_json(read_file(file), file);
      model::parse_retarget_map(m.map.dump(), file);
    } catch (const Error& e) {
      map.fail_plain(e.what());
    }
  } else if (map.raw().is_object()) {
    m.map = map.raw();
    model::parse_retarget_map(m.map.dump(), label + ": " + map.path());
  } else {
    map.fail("a map file or a map object {\"joints\": {...}, \"scale\": S, \"every\": N}");
  }
  shot.motion = m;
}

void read_refine(Shot& shot, const Node& n) {
  n.object({"factor", "edge_length", "loop"});
  ShotRefine r;
  if (n.has("factor") == n.has("edge_length"))
    n.fail_plain("give exactly one of \"factor\" and \"edge_length\"");
  if (n.has("factor")) r.factor = n["factor"].number(1, 64, "a factor within [1, 64]");
  if (n.has("edge_length")) {
    r.edge_length = n["edge_length"].number(1e-6, 1, "an edge length within (0, 1] m");
  }
  if (n.has("loop")) r.loop = n["loop"].boolean();
  shot.refine = r;
}

void read_formats(Shot& shot, const Node& n) {
  const char* what = "a list of output formats from obj, ply, glb, pc2";
  const size_t count = n.array("output formats (obj, ply, glb, pc2)");
  if (count == 0) n.fail(what);
  std::vector<std::string> out;
  for (size_t i = 0; i < count; ++i) {
    const std::string f = n.at(i).string(what);
    if (!kFormats.count(f)) n.at(i).fail(what);
    for (const auto& g : out)
      if (g == f) n.at(i).fail_plain("\"" + f + "\" is listed twice");
    out.push_back(f);
  }
  auto has = [&](const char* f) {
    for (const auto& g : out)
      if (g == f) return true;
    return false;
  };
  // A requeued shot resumes from its frames on disk; glb and pc2 are assembled from the OBJs.
  if (!has("obj") && !has("ply"))
    n.fail_plain("a batch bake writes its frames: list \"obj\" or \"ply\"");
  if ((has("glb") || has("pc2")) && !has("obj"))
    n.fail_plain(
        "glb and pc2 are assembled from the obj frames when a shot resumes: list \"obj\" too");
  shot.formats = out;
}

// One key of a shot (or of the defaults) into `shot`.
void read_shot_key(Shot& shot, const std::string& key, const Node& n, const std::string& dir,
                   const std::string& label) {
  if (key == "scene")
    shot.scene = resolve(dir, n.string("the path of a scene file"));
  else if (key == "motion")
    read_motion(shot, n, dir, label);
  else if (key == "frames")
    read_frames(shot, n);
  else if (key == "fps")
    shot.fps = n.number(1e-3, 1000, "frames per second within (0, 1000]");
  else if (key == "substeps")
    shot.substeps = n.integer(1, 100, "an integer within [1, 100]");
  else if (key == "refine")
    read_refine(shot, n);
  else if (key == "format")
    read_formats(shot, n);
  else if (key == "compress")
    shot.compress = n.boolean();
}

#define LEMAN_SHOT_KEYS \
  "scene", "motion", "frames", "fps", "substeps", "refine", "format", "compress"

bool all_digits(const std::string& s, size_t from, size_t to) {
  if (from >= to) return false;
  for (size_t i = from; i < to; ++i)
    if (!std::isdigit(static_cast<unsigned char>(s[i]))) return false;
  return true;
}

// Slurm's time formats: MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS.
bool slurm_time(const std::string& v) {
  size_t at = 0;
  const size_t dash = v.find('-');
  if (dash != std::string::npos) {
    if (!all_digits(v, 0, dash)) return false;
    at = dash + 1;
  }
  int fields = 0;
  while (at <= v.size()) {
    const size_t colon = std::min(v.find(':', at), v.size());
    if (!all_digits(v, at, colon)) return false;
    ++fields;
    at = colon + 1;
  }
  return fields >= 1 && fields <= 3;
}

void read_slurm(SlurmOptions& s, const Node& n) {
  n.object({"partition", "time", "cpus_per_task", "mem_per_task", "throttle", "sbatch_options"});
  auto text = [&](const char* key, SlurmValue kind, std::string& out) {
    if (!n.has(key)) return;
    out = n[key].string("a string");
    if (!valid_slurm_value(kind, out)) n[key].fail(slurm_value_expected(kind));
  };
  text("partition", SlurmValue::partition, s.partition);
  text("time", SlurmValue::time, s.time);
  text("mem_per_task", SlurmValue::memory, s.mem_per_task);
  if (n.has("cpus_per_task"))
    s.cpus_per_task = n["cpus_per_task"].integer(1, 4096, "an integer within [1, 4096]");
  if (n.has("throttle"))
    s.throttle = n["throttle"].integer(1, 1000000, "an integer within [1, 1000000]");
  if (n.has("sbatch_options")) {
    const Node o = n["sbatch_options"];
    const size_t count = o.array("sbatch options (\"--option=value\")");
    for (size_t i = 0; i < count; ++i) {
      const std::string v = o.at(i).string("an sbatch option \"--option=value\"");
      bool ok = v.size() > 2 && v.compare(0, 2, "--") == 0;
      for (unsigned char c : v) ok = ok && c >= 0x21 && c < 0x7f;
      if (!ok) o.at(i).fail("an sbatch option \"--option=value\" (one word, no spaces)");
      for (const char* own :
           {"--array", "--output", "--error", "--open-mode", "--requeue", "--no-requeue"})
        if (v.compare(0, std::strlen(own), own) == 0)
          o.at(i).fail_plain(std::string(own) + " is set by leman batch itself");
      s.sbatch_options.push_back(v);
    }
  }
}

}  // namespace

std::string Shot::format_list() const {
  std::string out;
  for (const auto& f : formats) out += (out.empty() ? "" : ",") + f;
  return out;
}

bool valid_slurm_value(SlurmValue kind, const std::string& v) {
  if (v.empty() || v.size() > 200) return false;
  switch (kind) {
    case SlurmValue::time:
      return slurm_time(v);
    case SlurmValue::memory: {
      size_t digits = 0;
      while (digits < v.size() && std::isdigit(static_cast<unsigned char>(v[digits]))) ++digits;
      return digits > 0 && v[0] != '0' &&
             (digits == v.size() ||
              (digits + 1 == v.size() && std::string("KMGT").find(v.back()) != std::string::npos));
    }
    case SlurmValue::partition:
      for (unsigned char c : v)
        if (!std::isalnum(c) && c != '_' && c != '-' && c != ',' && c != '.') return false;
      return true;
  }
  return false;
}

const char* slurm_value_expected(SlurmValue kind) {
  switch (kind) {
    case SlurmValue::time:
      return "a Slurm time limit (MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS)";
    case SlurmValue::memory:
      return "a memory size such as 500M, 4G or 2048 (MB)";
    case SlurmValue::partition:
      break;
  }
  return "a partition name (letters, digits, '_', '-', '.'; several separated by commas)";
}

Manifest parse_manifest(const std::string& text, const std::string& name,
                        const std::string& dir_in) {
  const model::json j = model::parse_json(text, name);
  const std::string dir = absolute_path(dir_in.empty() ? "." : dir_in);
  const Node root(j, "", name);
  root.object({"leman_batch", "defaults", "shots", "slurm"});
  if (!root.has("leman_batch"))
    root.fail_plain("missing required key 'leman_batch' (the format version, 1)");
  root["leman_batch"].integer(1, kBatchVersion,
                              "the batch format version 1 (this leman reads version 1)");
  Manifest m;
  m.path = name;
  Shot base;
  if (root.has("defaults")) {
    const Node d = root["defaults"];
    d.object({LEMAN_SHOT_KEYS});
    d.each([&](const std::string& key, const Node& v) { read_shot_key(base, key, v, dir, name); });
  }
  if (root.has("slurm")) read_slurm(m.slurm, root["slurm"]);
  const Node shots = root["shots"];
  const size_t count = shots.array("shots");
  if (count == 0) shots.fail("at least one shot");
  std::set<std::string> names;
  for (size_t i = 0; i < count; ++i) {
    const Node s = shots.at(i);
    if (!s.raw().is_object()) s.fail("a shot object {\"name\": ..., \"scene\": ..., ...}");
    if (!s.has("name")) s.fail_plain("missing required key 'name' (the shot's name and folder)");
    const std::string shot_name = s["name"].string("a shot name");
    if (!valid_name(shot_name))
      s["name"].fail(
          "a shot name of letters, digits, '_', '-' and '.' (at most 80, starting with a letter or "
          "digit)");
    if (!names.insert(shot_name).second)
      s["name"].fail_plain("a second shot named '" + shot_name + "'");
    const std::string label = name + ": shot '" + shot_name + "'";
    const Node labelled(s.raw(), s.path(), label);
    labelled.object({"name", LEMAN_SHOT_KEYS});
    Shot shot = base;
    shot.name = shot_name;
    labelled.each([&](const std::string& key, const Node& v) {
      if (key != "name") read_shot_key(shot, key, v, dir, label);
    });
    if (shot.scene.empty()) labelled.fail_plain("no \"scene\" (in the shot or in \"defaults\")");
    if (shot.compress &&
        std::find(shot.formats.begin(), shot.formats.end(), "glb") == shot.formats.end())
      labelled.fail_plain("\"compress\" applies to the glb output: list \"glb\" in \"format\"");
    m.shots.push_back(std::move(shot));
  }
  return m;
}

Manifest read_manifest(const std::string& path) {
  return parse_manifest(read_file(path), path, parent_dir(path));
}

nlohmann::ordered_json shot_to_json(const Shot& s) {
  nlohmann::ordered_json o;
  o["name"] = s.name;
  o["scene"] = s.scene;
  if (s.motion) o["motion"] = {{"bvh", s.motion->bvh}, {"map", s.motion->map}};
  if (s.frames > 0) o["frames"] = {s.first, s.first + s.frames - 1};
  if (s.fps > 0) o["fps"] = s.fps;
  if (s.substeps > 0) o["substeps"] = s.substeps;
  if (s.refine) {
    nlohmann::ordered_json r;
    if (s.refine->factor > 0)
      r["factor"] = s.refine->factor;
    else
      r["edge_length"] = s.refine->edge_length;
    r["loop"] = s.refine->loop;
    o["refine"] = r;
  }
  o["format"] = s.formats;
  o["compress"] = s.compress;
  return o;
}

std::string manifest_to_json(const Manifest& m) {
  nlohmann::ordered_json o;
  o["leman_batch"] = kBatchVersion;
  const SlurmOptions& s = m.slurm;
  nlohmann::ordered_json slurm = nlohmann::ordered_json::object();
  if (!s.partition.empty()) slurm["partition"] = s.partition;
  if (!s.time.empty()) slurm["time"] = s.time;
  if (s.cpus_per_task > 0) slurm["cpus_per_task"] = s.cpus_per_task;
  if (!s.mem_per_task.empty()) slurm["mem_per_task"] = s.mem_per_task;
  if (s.throttle > 0) slurm["throttle"] = s.throttle;
  if (!s.sbatch_options.empty()) slurm["sbatch_options"] = s.sbatch_options;
  o["slurm"] = slurm;
  nlohmann::ordered_json shots = nlohmann::ordered_json::array();
  for (const auto& shot : m.shots) shots.push_back(shot_to_json(shot));
  o["shots"] = shots;
  return o.dump(2) + "\n";
}

}  // namespace leman::app
