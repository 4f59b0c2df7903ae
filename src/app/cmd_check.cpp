// `leman check`: the skin's joint checks on any bake folder - LEMAN's own (bake.json names the
// scene and the frames) or another tool's OBJ sequence, checked against a scene's muscles.
#include <dirent.h>
#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <vector>

#include "app/args.h"
#include "app/subcommands.h"
#include "core/progress.h"
#include "core/files.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "document/skin_checks.h"
#include "mesh/obj_io.h"
#include "rig/animation.h"

namespace leman::app {
namespace {

struct BakeFrame {
  std::string file;
  double time = 0;
};

bool exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

// The frames of a LEMAN bake, from its bake.json; `scene_file` gets the scene it names.
std::vector<BakeFrame> bake_frames(const std::string& dir, std::string& scene_file) {
  const std::string path = join_path(dir, "bake.json");
  nlohmann::json meta;
  try {
    meta = nlohmann::json::parse(read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": not a valid bake.json (" + e.what() + ")");
  }
  if (!meta.contains("frames") || !meta["frames"].is_array()) throw Error(path + ": no frames");
  if (meta.contains("scene_file") && meta["scene_file"].is_string()) scene_file = meta["scene_file"];
  std::vector<BakeFrame> out;
  for (size_t f = 0; f < meta["frames"].size(); ++f) {
    const auto& e = meta["frames"][f];
    if (!e.is_object() || !e.contains("file") || !e["file"].is_string() || !e.contains("time") || !e["time"].is_number())
      throw Error(path + ": frames[" + std::to_string(f) + "] has no file and time");
    out.push_back({join_path(dir, e["file"].get<std::string>()), e["time"].get<double>()});
  }
  return out;
}

// Another tool's sequence: every .obj in the folder, in name order, one per frame at `fps`.
std::vector<BakeFrame> obj_sequence(const std::string& dir, double fps) {
  std::vector<std::string> names;
  if (DIR* d = ::opendir(dir.c_str())) {
    while (const dirent* e = ::readdir(d)) {
      const std::string n = e->d_name;
      if (n.size() > 4 && n.compare(n.size() - 4, 4, ".obj") == 0) names.push_back(n);
    }
    ::closedir(d);
  } else {
    throw Error(dir + ": cannot read the folder");
  }
  std::sort(names.begin(), names.end());
  if (names.empty()) throw Error(dir + ": no bake.json and no .obj frames");
  std::vector<BakeFrame> out;
  for (size_t f = 0; f < names.size(); ++f) out.push_back({join_path(dir, names[f]), double(f) / fps});
  return out;
}

}  // namespace

int cmd_check(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"scene", "fps", "spacing"}, {"help", "json"});
  if (a.has("help")) {
    std::cout << "leman check BAKE_DIR [--scene SCENE] [--fps F] [--spacing S] [--json]\n"
                 "  The skin's joint checks on every frame of a bake: self-intersecting triangle pairs\n"
                 "  (pairs sharing no vertex, exact predicates), the deepest point of any skin triangle\n"
                 "  inside a muscle (triangles sampled at most S apart, default half a voxel), and the\n"
                 "  largest vertex motion per frame while every DOF and activation is still. A LEMAN\n"
                 "  bake names its scene in bake.json; any other folder of OBJ frames (one per frame\n"
                 "  in name order, F frames per second, default the scene's) needs --scene. Exits 1\n"
                 "  when a frame has a self-intersection, a triangle deeper than half a voxel, or moves\n"
                 "  1 mm or more in a frame once the posture has been still for 0.4 s. Also reports the\n"
                 "  largest area of a free skin triangle over its rest area (the scene's skin, or the\n"
                 "  first frame of another tool's sequence).\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("check takes exactly one BAKE_DIR");
  const std::string dir = a.pos[0];
  std::string scene_file = a.has("scene") ? a.get("scene") : "";
  const bool lemans = exists(join_path(dir, "bake.json"));
  std::string named;
  std::vector<BakeFrame> frames;
  if (lemans) frames = bake_frames(dir, named);
  if (scene_file.empty()) scene_file = named;
  if (scene_file.empty()) throw Usage("the bake does not name its scene: give --scene SCENE");
  const model::Scene scene = model::load_scene(scene_file);
  double fps = scene.simulation.fps;
  if (a.has("fps")) {
    fps = parse_number(a.get("fps"), "--fps");
    if (!(fps > 0 && fps <= 1000)) throw Usage("--fps must be within (0, 1000]");
  }
  if (!lemans) frames = obj_sequence(dir, fps);
  model::SurfaceCheckOptions opt;
  if (a.has("spacing")) {
    opt.spacing = parse_number(a.get("spacing"), "--spacing");
    if (!(opt.spacing >= 1e-5 && opt.spacing <= 0.1)) throw Usage("--spacing must be within [0.00001, 0.1] m");
  }
  const model::Rig rig = model::build_rig(scene, stderr_progress);
  const model::CheckBars bars;
  const double bar = 0.5 * scene.implicit.voxel_size;
  nlohmann::ordered_json list = nlohmann::ordered_json::array();
  int failing = 0, worst_self = 0;
  double worst_surface = 0, worst_rest = 0, worst_stretch = 0, still_for = 0;
  Positions before, rest_shape;
  for (size_t f = 0; f < frames.size(); ++f) {
    if (stop_signal()) throw Cancelled{};  // Ctrl-C: between frames, nothing written yet
    const mesh::TriMesh m = mesh::read_obj(frames[f].file);
    const bool ours = m.triangles.rows() == rig.skin.mesh.triangles.rows() && m.triangles == rig.skin.mesh.triangles;
    const double t = frames[f].time;
    const auto joints = scene.skeleton.forward(model::evaluate(scene.skeleton, scene.animation, t, &scene.pose));
    const auto acts = scene.activations_at(t);
    const model::FrameCheck c =
        model::check_frame(m.vertices, m.triangles, ours ? &rig.skin.pin_link : nullptr, rig.muscles_at(joints, &acts), opt);
    if (f == 0) rest_shape = ours ? rig.skin.mesh.vertices : m.vertices;
    const double stretch = rest_shape.rows() == m.vertices.rows()
                               ? model::largest_stretch(m.vertices, rest_shape, m.triangles, ours ? &rig.skin.pin_link : nullptr)
                               : 0.0;
    worst_stretch = std::max(worst_stretch, stretch);
    bool still = false;
    double rest = -1;
    if (f > 0 && before.rows() == m.vertices.rows()) {
      const double t0 = frames[f - 1].time;
      const int sub = std::max(1, scene.simulation.substeps);
      still = true;
      for (int s = 1; s <= sub && still; ++s) still = model::same_posture(scene, t0, t0 + (t - t0) * s / sub);
      if (still) {
        still_for += t - t0;
        rest = model::largest_motion(m.vertices, before);
      }
    }
    if (!still) still_for = 0;
    before = m.vertices;
    const bool settled = still && still_for >= bars.settle - 1e-9;
    const bool bad = c.self_intersections > 0 || c.surface_penetration > bar || (settled && rest >= bars.rest_motion);
    failing += bad;
    worst_self = std::max(worst_self, c.self_intersections);
    worst_surface = std::max(worst_surface, c.surface_penetration);
    if (settled) worst_rest = std::max(worst_rest, rest);
    list.push_back({{"frame", f},
                    {"file", frames[f].file},
                    {"time", t},
                    {"self_intersections", c.self_intersections},
                    {"surface_penetration", c.surface_penetration},
                    {"pinned_surface_penetration", c.pinned_surface_penetration},
                    {"stretch", stretch},
                    {"deepest_triangle", c.deepest_triangle},
                    {"deepest_muscle", c.deepest_muscle >= 0 ? nlohmann::ordered_json(scene.muscles[size_t(c.deepest_muscle)].name)
                                                             : nlohmann::ordered_json(nullptr)},
                    {"still", still},
                    {"still_for", still ? still_for : 0.0},
                    {"rest_motion", rest < 0 ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(rest)},
                    {"ok", !bad}});
    if (!a.has("json") && bad)
      std::printf("frame %4zu  t %6.3f s  self-intersections %5d  surface penetration %6.2f mm%s\n", f, t,
                  c.self_intersections, 1e3 * c.surface_penetration,
                  settled ? (", rest motion " + std::to_string(1e3 * rest) + " mm").c_str() : "");
  }
  nlohmann::ordered_json o;
  o["dir"] = dir;
  o["scene"] = scene_file;
  o["frames"] = frames.size();
  o["failing_frames"] = failing;
  o["max_self_intersections"] = worst_self;
  o["max_surface_penetration"] = worst_surface;
  o["surface_penetration_bar"] = bar;
  o["max_settled_rest_motion"] = worst_rest;
  o["rest_motion_bar"] = bars.rest_motion;
  o["max_stretch"] = worst_stretch;
  o["ok"] = failing == 0;
  if (a.has("json")) {
    o["per_frame"] = list;
    std::cout << o.dump(2) << "\n";
  } else {
    std::printf("%zu frames: self-intersections %d at most, surface penetration %.3g mm at most (bar %.3g), rest motion "
                "%.3g mm per frame at most once still for %.1f s (bar %.3g); triangles stretched to %.3g x their rest area at "
                "most; %d frames fail\n",
                frames.size(), worst_self, 1e3 * worst_surface, 1e3 * bar, 1e3 * worst_rest, bars.settle,
                1e3 * bars.rest_motion, worst_stretch, failing);
  }
  return failing == 0 ? 0 : 1;
}

}  // namespace leman::app
