// Subcommands: info, run, bake, render. Every failure prints one clear message and exits non-zero.
#include "app/cli.h"

#include <unistd.h>

#include <atomic>
#include <csignal>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <vector>

#include "app/bench.h"
#include "app/render_scene.h"
#include "app/plot.h"
#include "app/soak.h"
#include "app/viewer/viewer.h"
#include "ui/png.h"
#include "core/error.h"
#include "document/rig_build.h"
#include "core/files.h"
#include "implicit/superquadric.h"
#include "mesh/obj_io.h"
#include "document/bake.h"
#include "formats/bvh.h"
#include "document/commands.h"
#include "formats/gltf.h"
#include "formats/import_model.h"
#include "mesh/ply_io.h"
#include "document/refine.h"
#include "document/scene_io.h"

namespace leman::app {
namespace {

const char* kUsage = R"(leman - layered elastic characters: skeleton, muscles, fat, sliding skin

usage: leman <command> [options]

commands:
  info SCENE [--json]                 what the scene holds: joints, muscles and volumes,
                                      skin size, animation length
  run SCENE --script FILE [--save OUT]
                                      apply a script of commands (one JSON object per line)
  bake SCENE --out DIR [--fps F] [--frames N] [--reference DIR] [--format obj,ply,glb,pc2] [--resume]
                                      simulate the animation; write DIR/skin_NNNN.obj (or
                                      .ply, skin.glb, skin.pc2) and DIR/bake.json
  render SCENE --time T --out PNG [--bake DIR] [--size WxH] [--skin-alpha A] [...]
                                      an offscreen picture of skin, muscles and bones at time T
  bench [implicit|sim|all] [--scene SCENE] [--repeats N] [--json]
                                      timing statistics (medians) of the hot paths
  refine SCENE (--factor K | --edge-length L) --out OUT [--loop] [--json]
                                      a new scene whose skin is finer (about K^2 the
                                      vertices), every layer carried over
  plot BAKE_DIR --out PNG             the bake's per-frame statistics as a picture
  soak SCENE [--frames N] [--seed S] [--key-every SECONDS] [--json]
                                      a long bake of random key postures: penetration and
                                      memory over thousands of frames
  view [SCENE] [--script EVENTS] [--screenshot PNG] [--exit] [--record EVENTS] [...]
                                      the interactive modeler (GLFW + ImGui window)
  import-model FILE --new OUT [--scale S]
                                      a scene from a character made elsewhere (FBX, COLLADA,
                                      glTF, ...): its skeleton and its mesh as the skin
  import-bvh BVH (--new OUT [--scale S] [--every N] | --scene SCENE --map MAP --out OUT)
                                      a new scene from motion capture (skeleton, key postures,
                                      an ellipsoid muscle per bone), or its motion retargeted
                                      onto an existing scene by a joint-name map

Run `leman <command> --help` for details. Formats: docs/scene-format.md, docs/commands.md.
)";

struct Usage : Error {
  using Error::Error;
};

// Parsed arguments: positionals and --options (flags have no value).
struct Args {
  std::vector<std::string> pos;
  std::map<std::string, std::string> opt;
  bool has(const std::string& k) const { return opt.count(k) > 0; }
  std::string get(const std::string& k) const {
    auto it = opt.find(k);
    if (it == opt.end()) throw Usage("missing required option --" + k);
    return it->second;
  }
};

Args parse(int argc, char** argv, int first, const std::set<std::string>& valued,
           const std::set<std::string>& flags) {
  Args a;
  for (int i = first; i < argc; ++i) {
    std::string s = argv[i];
    if (s.rfind("--", 0) == 0) {
      const std::string k = s.substr(2);
      if (flags.count(k)) {
        a.opt[k] = "";
      } else if (valued.count(k)) {
        if (i + 1 >= argc) throw Usage("option --" + k + " needs a value");
        a.opt[k] = argv[++i];
      } else {
        throw Usage("unknown option " + s);
      }
    } else {
      a.pos.push_back(s);
    }
  }
  return a;
}

double parse_number(const std::string& s, const std::string& what) {
  try {
    size_t used = 0;
    const double v = std::stod(s, &used);
    if (used != s.size() || !std::isfinite(v)) throw Usage("");
    return v;
  } catch (...) {
    throw Usage(what + " must be a number, got '" + s + "'");
  }
}

int parse_int(const std::string& s, const std::string& what, int lo, int hi) {
  const double v = parse_number(s, what);
  if (v != std::floor(v) || v < lo || v > hi)
    throw Usage(what + " must be an integer within [" + std::to_string(lo) + ", " +
                std::to_string(hi) + "], got '" + s + "'");
  return int(v);
}

// --size WxH into width and height, each within [lo, 8192].
void parse_size(const Args& a, int& width, int& height, int lo_w, int lo_h, const char* example) {
  if (!a.has("size")) return;
  const std::string sz = a.get("size");
  const auto x = sz.find('x');
  if (x == std::string::npos) throw Usage(std::string("--size must look like ") + example);
  width = parse_int(sz.substr(0, x), "--size width", lo_w, 8192);
  height = parse_int(sz.substr(x + 1), "--size height", lo_h, 8192);
}

std::string one_scene(const Args& a, const char* cmd) {
  if (a.pos.size() != 1) throw Usage(std::string(cmd) + " takes exactly one SCENE file");
  return a.pos[0];
}

// Ctrl-C (SIGINT) or SIGTERM asks long work to stop cleanly through its progress callback.
std::atomic<bool> g_interrupted{false};
extern "C" void on_interrupt(int) { g_interrupted = true; }

// Progress on stderr: a live line on a terminal, a line per 10 % in a log. False once interrupted.
bool stderr_progress(double f, const std::string& stage) {
  if (g_interrupted) return false;
  static const bool tty = ::isatty(2);
  static int last_decile = -1;
  if (tty) {
    std::fprintf(stderr, "\r%5.1f%%  %-40s", 100.0 * f, stage.c_str());
    if (f >= 1.0) std::fprintf(stderr, "\n");
  } else {
    const int decile = int(f * 10 + 1e-9);
    if (decile != last_decile || f >= 1.0) {
      if (decile != last_decile) std::fprintf(stderr, "%5.1f%%  %s\n", 100.0 * f, stage.c_str());
      last_decile = f >= 1.0 ? -1 : decile;
    }
  }
  std::fflush(stderr);
  return true;
}

// Warns when skin generation dropped pieces of the surface (muscles that do not touch).
void warn_about_skin(const model::Rig& rig) {
  if (rig.skin_clean.components_dropped > 0)
    std::fprintf(stderr,
                 "leman: warning: the muscles form %d separate pieces; the skin covers only the "
                 "largest (move the muscles so they overlap, or raise fat.thickness)\n",
                 rig.skin_clean.components_dropped + 1);
}

int cmd_info(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {}, {"json", "help"});
  if (a.has("help")) {
    std::cout << "leman info SCENE [--json]\n  Loads the scene, builds its muscles and skin and "
                 "prints what it holds.\n";
    return 0;
  }
  const model::Scene s = model::load_scene(one_scene(a, "info"));
  const model::Rig rig = model::build_rig(s);
  warn_about_skin(rig);
  nlohmann::ordered_json o;
  o["name"] = s.name;
  nlohmann::ordered_json joints = nlohmann::ordered_json::array();
  for (const auto& j : s.skeleton.joints) {
    std::string axes;
    for (const auto& d : j.dofs) axes += d.axis;
    joints.push_back({{"name", j.name},
                      {"parent", j.parent < 0 ? "" : s.skeleton.joints[size_t(j.parent)].name},
                      {"dofs", axes}});
  }
  o["joints"] = joints;
  nlohmann::ordered_json muscles = nlohmann::ordered_json::array();
  for (size_t i = 0; i < s.muscles.size(); ++i)
    muscles.push_back(
        {{"name", s.muscles[i].name},
         {"kind", s.muscles[i].kind == model::MuscleKind::blobby ? "blobby" : "superquadric"},
         {"link", s.muscles[i].link},
         {"spans_to", s.muscles[i].span ? s.muscles[i].span->insertion_link : ""},
         {"sculpted", bool(s.muscles[i].sculpted)},
         {"volume", rig.muscle_sets[i].volume()},
         {"analytic_volume",
          s.muscles[i].kind == model::MuscleKind::superquadric && !s.muscles[i].sculpted
              ? nlohmann::ordered_json(implicit::volume(s.muscles[i].shape))
              : nlohmann::ordered_json(nullptr)}});
  o["muscles"] = muscles;
  o["skin"] = {{"source", s.skin.source},
               {"vertices", rig.skin.mesh.vertices.rows()},
               {"triangles", rig.skin.mesh.triangles.rows()},
               {"pinned", rig.skin.pinned_count()},
               {"area", mesh::surface_area(rig.skin.mesh.vertices, rig.skin.mesh.triangles)}};
  o["animation"] = {{"keys", s.animation.keys.size()}, {"duration", s.animation.duration()}};
  o["voxel_size"] = s.implicit.voxel_size;
  if (a.has("json")) {
    std::cout << o.dump(2) << "\n";
    return 0;
  }
  std::printf("scene      %s\n", s.name.c_str());
  std::printf("joints     %zu (%d DOFs)\n", s.skeleton.joints.size(), s.skeleton.dof_count());
  for (const auto& j : joints)
    std::printf("  %-14s parent %-12s dofs %s\n", j["name"].get<std::string>().c_str(),
                j["parent"].get<std::string>().c_str(), j["dofs"].get<std::string>().c_str());
  std::printf("muscles    %zu (voxel %.4g m)\n", s.muscles.size(), s.implicit.voxel_size);
  for (const auto& m : muscles) {
    std::printf("  %-18s %-12s on %-10s volume %8.2f cm^3", m["name"].get<std::string>().c_str(),
                m["kind"].get<std::string>().c_str(), m["link"].get<std::string>().c_str(),
                m["volume"].get<double>() * 1e6);
    if (!m["analytic_volume"].is_null())
      std::printf(" (closed form %.2f)", m["analytic_volume"].get<double>() * 1e6);
    if (m["sculpted"].get<bool>()) std::printf(" sculpted");
    if (!m["spans_to"].get<std::string>().empty())
      std::printf(" spans to %s", m["spans_to"].get<std::string>().c_str());
    std::printf("\n");
  }
  std::printf("skin       %ld vertices, %ld triangles, %d pinned (%s)\n",
              long(rig.skin.mesh.vertices.rows()), long(rig.skin.mesh.triangles.rows()),
              rig.skin.pinned_count(), s.skin.source.c_str());
  std::printf("animation  %zu keys, %.3g s\n", s.animation.keys.size(), s.animation.duration());
  return 0;
}

Positions read_baked_skin(const std::string& dir, long f, const model::Rig& rig, const std::string& scene);

struct Formats {
  bool obj = true, ply = false, glb = false, pc2 = false;
};

Formats parse_formats(const std::string& list) {
  Formats f;
  f.obj = false;
  size_t start = 0;
  while (start <= list.size()) {
    const size_t comma = std::min(list.find(',', start), list.size());
    const std::string name = list.substr(start, comma - start);
    if (name == "obj") f.obj = true;
    else if (name == "ply") f.ply = true;
    else if (name == "glb") f.glb = true;
    else if (name == "pc2") f.pc2 = true;
    else throw Usage("--format: unknown format '" + name + "' (expected obj, ply, glb, pc2, comma-separated)");
    start = comma + 1;
  }
  return f;
}

void do_bake(const model::Scene& s, const std::string& out, double fps, int frames,
             const std::string& reference = "", const Formats& formats = {},
             const std::string& contact_sheet_png = "", bool resume = false) {
  const auto t0 = std::chrono::steady_clock::now();
  const model::Rig rig = model::build_rig(s, stderr_progress);
  warn_about_skin(rig);
  const double rig_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  model::BakeOptions opt;
  opt.out_dir = out;
  opt.fps = fps;
  opt.frames = frames;
  opt.progress = stderr_progress;
  opt.reference_dir = reference;
  opt.write_obj = formats.obj || !reference.empty();
  opt.write_ply = formats.ply;
  opt.resume = resume;
  if (resume && (formats.glb || formats.pc2 || !contact_sheet_png.empty()) && !opt.write_obj)
    throw Usage("--resume with glb, pc2 or a contact sheet needs the obj frames (--format obj,...)");
  model::BakedFrames baked;
  if (formats.glb || formats.pc2 || !contact_sheet_png.empty())
    opt.on_frame = [&](int, double t, const Positions& x) {
      baked.times.push_back(t);
      baked.skin.push_back(x);
      baked.joints.push_back(s.skeleton.forward(model::evaluate(s.skeleton, s.animation, t, &s.pose)));
    };
  model::BakeResult r = model::bake(s, rig, opt);
  baked.fps = r.fps;
  if (resume && (formats.glb || formats.pc2 || !contact_sheet_png.empty())) {
    // The frames baked before the interruption come back from their OBJ files.
    model::BakedFrames all;
    all.fps = r.fps;
    for (size_t f = 0; f < r.frames.size(); ++f) {
      const double t = r.frames[f].time;
      all.times.push_back(t);
      all.skin.push_back(read_baked_skin(out, long(f), rig, s.name));
      all.joints.push_back(s.skeleton.forward(model::evaluate(s.skeleton, s.animation, t, &s.pose)));
    }
    baked = std::move(all);
  }
  if (formats.glb) {
    model::write_glb(join_path(out, "skin.glb"), s, rig, baked);
    std::fprintf(stderr, "wrote %s\n", join_path(out, "skin.glb").c_str());
  }
  if (!contact_sheet_png.empty() && !baked.skin.empty()) {
    // Twelve frames evenly through the bake, four to a row.
    const int tiles = std::min<int>(12, int(baked.skin.size()));
    RenderRequest req;
    req.width = 320;
    req.height = 240;
    Box3 box;
    for (size_t f = 0; f < baked.skin.size(); ++f) box.extend(picture_box(baked.skin[f], baked.joints[f]));
    Pictures pictures(req.width, req.height);
    std::vector<std::vector<unsigned char>> images;
    for (int k = 0; k < tiles; ++k) {
      const size_t f = tiles == 1 ? 0 : size_t(std::lround(double(k) * double(baked.skin.size() - 1) / (tiles - 1)));
      images.push_back(pictures.draw(s, rig, baked.skin[f], baked.joints[f], s.activations_at(baked.times[f]), req, box));
    }
    int sw = 0, sh = 0;
    const auto sheet = contact_sheet(images, req.width, req.height, 4, sw, sh);
    ui::write_png(contact_sheet_png, sw, sh, sheet);
    std::fprintf(stderr, "wrote the contact sheet %s (%d frames)\n", contact_sheet_png.c_str(), tiles);
  }
  if (formats.pc2) {
    mesh::write_obj(join_path(out, "skin_rest.obj"), rig.skin.mesh);
    model::write_pc2(join_path(out, "skin.pc2"), baked);
    std::fprintf(stderr, "wrote %s and %s\n", join_path(out, "skin.pc2").c_str(),
                 join_path(out, "skin_rest.obj").c_str());
  }
  r.rig_ms = rig_ms;
  r.total_ms += rig_ms;
  write_file_atomic(join_path(out, "bake.json"), model::bake_json(s, r));
  double worst = 0;
  bool finite = true;
  for (const auto& f : r.frames) {
    worst = std::max(worst, f.max_penetration);
    finite = finite && f.finite;
  }
  std::fprintf(stderr,
               "baked %zu frames of %ld skin vertices in %.2f s (rig %.2f s, %.2f ms/step); "
               "max penetration %.3g m (voxel %.3g m)%s\n",
               r.frames.size(), r.vertices, r.total_ms / 1000, rig_ms / 1000, r.mean_step_ms(), worst,
               r.voxel_size, finite ? "" : "; NON-FINITE steps were undone");
  if (!reference.empty() && !r.frames.empty()) {
    double mean = 0, worst_ref = 0;
    for (const auto& f : r.frames) {
      mean += f.reference_mean;
      worst_ref = std::max(worst_ref, f.reference_max);
    }
    std::fprintf(stderr, "against %s: mean surface distance %.3g m, largest %.3g m\n", reference.c_str(),
                 mean / double(r.frames.size()), worst_ref);
  }
  if (!finite) throw Error("bake: the simulation produced non-finite values (see bake.json)");
}

int cmd_bake(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"out", "fps", "frames", "reference", "format", "contact-sheet"},
                       {"help", "resume"});
  if (a.has("help")) {
    std::cout << "leman bake SCENE --out DIR [--fps F] [--frames N] [--reference DIR] [--format LIST]\n"
                 "  Simulates the key-posture animation and writes DIR/skin_NNNN.obj per frame and\n"
                 "  DIR/bake.json (settings and per-frame time, max_penetration, max_fat_violation,\n"
                 "  steps, ms, finite). Progress goes to stderr; Ctrl-C stops after the current frame\n"
                 "  with the frames so far and their bake.json written.\n"
                 "  --reference DIR compares every frame with the same frame of another bake (e.g.\n"
                 "  the low-resolution one) and records the mean surface distance in bake.json.\n"
                 "  --format obj,ply,glb,pc2 chooses the outputs (default obj): per-frame OBJ / PLY\n"
                 "  skins, DIR/skin.glb (glTF 2.0: skin with morph-target animation, skeleton,\n"
                 "  muscles) and DIR/skin.pc2 with DIR/skin_rest.obj (point cache).\n"
                 "  --contact-sheet PNG renders 12 frames evenly through the bake into one picture.\n"
                 "  --resume continues a bake stopped by Ctrl-C / SIGTERM in DIR (same scene and\n"
                 "  options): the result is the same as an uninterrupted bake.\n";
    return 0;
  }
  const std::string path = one_scene(a, "bake");
  const std::string out = a.get("out");
  const double fps = a.has("fps") ? parse_number(a.get("fps"), "--fps") : 0;
  if (a.has("fps") && (fps <= 0 || fps > 1000)) throw Usage("--fps must be within (0, 1000]");
  const int frames = a.has("frames") ? parse_int(a.get("frames"), "--frames", 1, 1000000) : 0;
  const Formats formats = a.has("format") ? parse_formats(a.get("format")) : Formats{};
  do_bake(model::load_scene(path), out, fps, frames, a.has("reference") ? a.get("reference") : "", formats,
          a.has("contact-sheet") ? a.get("contact-sheet") : "", a.has("resume"));
  return 0;
}

int cmd_refine(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"factor", "edge-length", "out"}, {"help", "loop", "json"});
  if (a.has("help")) {
    std::cout << "leman refine SCENE (--factor K | --edge-length L) --out OUT [--loop] [--json]\n"
                 "  Writes a new scene OUT whose skin is remeshed to edge length L (or the current\n"
                 "  mean edge / K: about K^2 the vertices), with fat, tissue, anchors and pins\n"
                 "  interpolated onto it; the skin and its layers go to OUT's .skin.ply beside it.\n"
                 "  --loop uses Loop subdivision (K a power of 2) instead of isotropic remeshing.\n"
                 "  Sizes above 2 000 000 vertices are refused before any work. Ctrl-C cancels\n"
                 "  and writes nothing.\n";
    return 0;
  }
  const std::string path = one_scene(a, "refine");
  const std::string out = a.get("out");
  model::RefineOptions opt;
  if (a.has("factor") == a.has("edge-length")) throw Usage("give exactly one of --factor and --edge-length");
  if (a.has("factor")) {
    opt.factor = parse_number(a.get("factor"), "--factor");
    if (opt.factor < 1 || opt.factor > 64) throw Usage("--factor must be within [1, 64]");
  } else {
    opt.edge_length = parse_number(a.get("edge-length"), "--edge-length");
    if (opt.edge_length <= 0 || opt.edge_length > 1) throw Usage("--edge-length must be within (0, 1] m");
  }
  opt.loop = a.has("loop");
  opt.progress = stderr_progress;
  const model::Scene scene = model::load_scene(path);
  const model::Rig rig = model::build_rig(scene, stderr_progress);
  model::RefineReport rep;
  const model::Scene fine = model::refine_scene(scene, rig, opt, &rep);
  model::save_scene(out, fine);
  nlohmann::ordered_json o;
  auto quality = [](const mesh::MeshQuality& q) {
    return nlohmann::ordered_json{{"min_angle_deg", q.min_angle_deg}, {"edge_mean", q.edge_mean},
                                  {"edge_min", q.edge_min}, {"edge_max", q.edge_max}, {"edge_cv", q.edge_cv}};
  };
  o["vertices_before"] = rep.vertices_before;
  o["vertices_after"] = rep.vertices_after;
  o["target_edge"] = rep.target_edge;
  o["before"] = quality(rep.before);
  o["after"] = quality(rep.after);
  o["edges_within_0.8_1.33"] = rep.edges_within;
  o["rest_mean_distance"] = rep.rest_mean_distance;
  o["rest_max_distance"] = rep.rest_max_distance;
  o["ms"] = rep.ms;
  if (a.has("json")) {
    std::cout << o.dump(2) << "\n";
  } else {
    std::printf("refined %ld -> %ld skin vertices (target edge %.4g m) in %.2f s\n", rep.vertices_before,
                rep.vertices_after, rep.target_edge, rep.ms / 1000);
    std::printf("  before: min angle %.1f deg, edges %.4g m mean, spread (cv) %.3f\n",
                rep.before.min_angle_deg, rep.before.edge_mean, rep.before.edge_cv);
    std::printf("  after:  min angle %.1f deg, edges %.4g m mean, spread (cv) %.3f, %.1f %% within "
                "[0.8, 1.33] x target\n",
                rep.after.min_angle_deg, rep.after.edge_mean, rep.after.edge_cv, 100 * rep.edges_within);
    std::printf("  rest skin to the old one: mean %.3g m, largest %.3g m\n", rep.rest_mean_distance,
                rep.rest_max_distance);
    std::printf("wrote %s\n", out.c_str());
  }
  return 0;
}

int cmd_run(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"script", "save"}, {"help"});
  if (a.has("help")) {
    std::cout << "leman run SCENE --script FILE [--save OUT]\n"
                 "  Applies the commands in FILE (one JSON object per line, see docs/commands.md).\n"
                 "  The whole script is checked first: an invalid line is reported with its number\n"
                 "  and nothing is changed or written.\n";
    return 0;
  }
  const std::string path = one_scene(a, "run");
  const std::string script = a.get("script");
  model::Document doc(model::load_scene(path));
  doc.progress = stderr_progress;
  doc.on_bake = [](const model::Scene& s, const model::BakeRequest& r) {
    do_bake(s, r.out_dir, r.fps, r.frames);
  };
  model::run_script(doc, read_file(script), script);
  if (a.has("save")) model::save_scene(a.get("save"), doc.scene());
  return 0;
}

// A bake folder's frame rate and frame count (from bake.json), checked.
void read_bake_meta(const std::string& dir, double& fps, long& count) {
  const std::string bj = join_path(dir, "bake.json");
  nlohmann::json meta;
  try {
    meta = nlohmann::json::parse(read_file(bj));
  } catch (const nlohmann::json::exception& e) {
    throw Error(bj + ": not a valid bake.json (" + e.what() + ")");
  }
  if (!meta.contains("fps") || !meta["fps"].is_number() || !meta.contains("frames") || !meta["frames"].is_array())
    throw Error(bj + ": missing fps or frames");
  fps = meta["fps"].get<double>();
  count = long(meta["frames"].size());
  if (count == 0 || !(fps > 0)) throw Error(bj + ": the bake has no frames");
}

Positions read_baked_skin(const std::string& dir, long f, const model::Rig& rig, const std::string& scene) {
  char name[32];
  std::snprintf(name, sizeof name, "skin_%04ld.obj", f);
  const mesh::TriMesh m = mesh::read_obj(join_path(dir, name));
  if (m.vertices.rows() != rig.skin.mesh.vertices.rows() || m.triangles.rows() != rig.skin.mesh.triangles.rows() ||
      m.triangles != rig.skin.mesh.triangles)
    throw Error(join_path(dir, name) + ": this bake does not belong to " + scene + " (different skin mesh)");
  return m.vertices;
}

std::string numbered(const std::string& prefix, long i) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "_%04ld.png", i);
  std::string p = prefix;
  if (p.size() > 4 && p.substr(p.size() - 4) == ".png") p.resize(p.size() - 4);
  return p + buf;
}

int cmd_render(int argc, char** argv) {
  const Args a = parse(argc, argv, 2,
                       {"time", "out", "bake", "size", "skin-alpha", "yaw", "pitch", "turntable", "frames"},
                       {"help", "no-bones", "no-muscles", "wireframe"});
  if (a.has("help")) {
    std::cout << "leman render SCENE --time T --out PNG [--bake DIR] [--size WxH] [--skin-alpha A]\n"
                 "             [--yaw DEG] [--pitch DEG] [--no-bones] [--no-muscles] [--wireframe]\n"
                 "             [--turntable N] [--frames A:B]\n"
                 "  Renders skin (translucent by default), muscles and bones at time T offscreen\n"
                 "  (EGL, no display needed). With --bake the skin is the baked frame nearest T;\n"
                 "  without it the skin is simulated from the start up to T.\n"
                 "  --turntable N writes N pictures around the character (PNG_0000.png, ...).\n"
                 "  --frames A:B (with --bake, instead of --time) writes baked frames A to B as a\n"
                 "  PNG sequence (PNG_000A.png ... PNG_000B.png), framed alike.\n";
    return 0;
  }
  const std::string path = one_scene(a, "render");
  const std::string out = a.get("out");
  RenderRequest req;
  parse_size(a, req.width, req.height, 16, 16, "960x720");
  if (a.has("skin-alpha")) {
    req.skin_alpha = float(parse_number(a.get("skin-alpha"), "--skin-alpha"));
    if (req.skin_alpha < 0 || req.skin_alpha > 1) throw Usage("--skin-alpha must be within [0, 1]");
  }
  req.bones = !a.has("no-bones");
  req.muscles = !a.has("no-muscles");
  req.wireframe = a.has("wireframe");
  if (a.has("yaw")) req.yaw_deg = parse_number(a.get("yaw"), "--yaw");
  if (a.has("pitch")) req.pitch_deg = parse_number(a.get("pitch"), "--pitch");
  const int turntable = a.has("turntable") ? parse_int(a.get("turntable"), "--turntable", 1, 3600) : 0;
  long first = 0, last = -1;
  if (a.has("frames")) {
    if (!a.has("bake")) throw Usage("--frames needs --bake");
    if (turntable) throw Usage("--frames and --turntable do not go together");
    const std::string r = a.get("frames");
    const auto colon = r.find(':');
    if (colon == std::string::npos) throw Usage("--frames must look like 0:60");
    first = parse_int(r.substr(0, colon), "--frames start", 0, 1000000);
    last = parse_int(r.substr(colon + 1), "--frames end", 0, 1000000);
    if (last < first) throw Usage("--frames: the end comes before the start");
  } else if (!a.has("time")) {
    throw Usage("missing required option --time");
  }
  const double t = a.has("time") ? parse_number(a.get("time"), "--time") : 0.0;
  if (t < 0) throw Usage("--time must be >= 0");
  const model::Scene s = model::load_scene(path);
  const model::Rig rig = model::build_rig(s);
  auto joints_at = [&](double time) { return s.skeleton.forward(model::evaluate(s.skeleton, s.animation, time, &s.pose)); };
  if (a.has("frames")) {
    double fps = 0;
    long count = 0;
    read_bake_meta(a.get("bake"), fps, count);
    if (last >= count) throw Error("--frames: the bake has frames 0 to " + std::to_string(count - 1));
    // One framing for the whole sequence, so the camera does not jump.
    Box3 box;
    std::vector<Positions> skins;
    for (long f = first; f <= last; ++f) {
      skins.push_back(read_baked_skin(a.get("bake"), f, rig, path));
      box.extend(picture_box(skins.back(), joints_at(double(f) / fps)));
    }
    Pictures pictures(req.width, req.height);
    for (long f = first; f <= last; ++f) {
      const double time = double(f) / fps;
      ui::write_png(numbered(out, f), req.width, req.height,
                    pictures.draw(s, rig, skins[size_t(f - first)], joints_at(time), s.activations_at(time), req, box));
    }
    std::fprintf(stderr, "rendered frames %ld to %ld as %s ... %s\n", first, last, numbered(out, first).c_str(),
                 numbered(out, last).c_str());
    return 0;
  }
  Positions skin;
  double time = t;
  if (a.has("bake")) {
    double fps = 0;
    long count = 0;
    read_bake_meta(a.get("bake"), fps, count);
    const long f = std::min<long>(count - 1, std::lround(t * fps));
    skin = read_baked_skin(a.get("bake"), f, rig, path);
    time = f / fps;
  } else {
    model::BakeOptions opt;
    opt.frames = int(std::floor(t * s.simulation.fps + 1e-9)) + 1;
    opt.on_frame = [&](int, double ft, const Positions& x) {
      skin = x;
      time = ft;
    };
    model::bake(s, rig, opt);
  }
  const auto joints = joints_at(time);
  if (turntable) {
    Pictures pictures(req.width, req.height);
    const double yaw0 = req.yaw_deg;
    for (int i = 0; i < turntable; ++i) {
      req.yaw_deg = yaw0 + 360.0 * i / turntable;
      ui::write_png(numbered(out, i), req.width, req.height,
                    pictures.draw(s, rig, skin, joints, s.activations_at(time), req));
    }
    std::fprintf(stderr, "rendered a %d-picture turntable at t = %.3f s: %s ... %s\n", turntable, time,
                 numbered(out, 0).c_str(), numbered(out, turntable - 1).c_str());
    return 0;
  }
  render_png(s, rig, skin, joints, s.activations_at(time), out, req);
  std::fprintf(stderr, "rendered %s at t = %.3f s (%dx%d)\n", out.c_str(), time, req.width, req.height);
  return 0;
}

int cmd_plot(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"out", "size"}, {"help"});
  if (a.has("help")) {
    std::cout << "leman plot BAKE_DIR --out PNG [--size WxH]\n"
                 "  Plots the bake's per-frame max penetration (with the half-voxel bar), max fat\n"
                 "  violation and simulation time from BAKE_DIR/bake.json.\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("plot takes exactly one BAKE_DIR");
  int w = 960, h = 720;
  parse_size(a, w, h, 200, 200, "960x720");
  plot_bake(a.pos[0], a.get("out"), w, h);
  std::fprintf(stderr, "plotted %s\n", a.get("out").c_str());
  return 0;
}

int cmd_view(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"script", "record", "screenshot", "size", "autosave", "listen"}, {"help", "exit"});
  if (a.has("help")) {
    std::cout << "leman view [SCENE] [--script EVENTS] [--record EVENTS] [--screenshot PNG] [--exit]\n"
                 "           [--size WxH] [--autosave SECONDS] [--listen SOCKET]\n"
                 "  The interactive modeler (needs a display; headless: xvfb-run). Without SCENE it\n"
                 "  starts a new scene with one root joint. --script replays an event file (mouse,\n"
                 "  keys, commands, waits, screenshots; docs/viewer.md) through the window's input\n"
                 "  path; --exit quits when it ends; --screenshot saves the last frame; --record\n"
                 "  writes this session's input as an event file. Unsaved changes are kept in\n"
                 "  SCENE.recovery.json every SECONDS (default 30); the next start offers them.\n"
                 "  --listen takes messages (commands, events, queries; one JSON object per line,\n"
                 "  answered by one) from other processes on the Unix socket SOCKET.\n";
    return 0;
  }
  if (a.pos.size() > 1) throw Usage("view takes at most one SCENE file");
  ViewOptions opt;
  if (!a.pos.empty()) opt.scene = a.pos[0];
  if (a.has("script")) opt.script = a.get("script");
  if (a.has("record")) opt.record = a.get("record");
  if (a.has("screenshot")) opt.screenshot = a.get("screenshot");
  if (a.has("listen")) opt.listen = a.get("listen");
  opt.exit_after_script = a.has("exit");
  if (opt.exit_after_script && opt.script.empty()) throw Usage("--exit needs --script");
  parse_size(a, opt.width, opt.height, 320, 240, "1280x720");
  if (a.has("autosave")) {
    opt.autosave_seconds = parse_number(a.get("autosave"), "--autosave");
    if (!(opt.autosave_seconds >= 0.1 && opt.autosave_seconds <= 3600))
      throw Usage("--autosave must be within [0.1, 3600] seconds");
  }
  return run_viewer(opt);
}

int cmd_import_model(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"new", "scale"}, {"help"});
  if (a.has("help")) {
    std::cout << "leman import-model FILE --new OUT [--scale S]\n"
                 "  Creates the scene OUT from a character made elsewhere (FBX, COLLADA, glTF, OBJ,\n"
                 "  PLY, ... read by assimp): the nodes that deform its mesh (its bones) and their\n"
                 "  ancestors become the skeleton, with bind-pose offsets and rest rotations and\n"
                 "  three rotation DOFs each; the meshes, welded, become the skin, written beside\n"
                 "  OUT as <stem>.skin.ply. A skin that is a closed manifold is bound as it is\n"
                 "  (skin.source \"mesh\"); otherwise the reason is printed and the scene generates\n"
                 "  its skin from the muscles you add. S converts file units to metres (default 1).\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("import-model takes exactly one model file");
  model::ModelImport opt;
  if (a.has("scale")) opt.scale = parse_number(a.get("scale"), "--scale");
  if (opt.scale <= 0) throw Usage("--scale must be positive");
  const std::string out = a.get("new");
  model::ImportedModel im = model::import_model(a.pos[0], opt);
  for (const auto& w : im.warnings) std::fprintf(stderr, "leman: warning: %s\n", w.c_str());
  std::string stem = out.substr(out.find_last_of('/') == std::string::npos ? 0 : out.find_last_of('/') + 1);
  if (stem.size() > 5 && stem.substr(stem.size() - 5) == ".json") stem.resize(stem.size() - 5);
  im.scene.name = stem;
  const std::string skin_file = stem + ".skin.ply";
  mesh::PlyMesh ply;
  ply.mesh = im.skin;
  ply.comments.push_back("skin imported from " + a.pos[0]);
  mesh::write_ply(join_path(parent_dir(out), skin_file), ply);
  if (!im.skin_problem) {
    im.scene.skin.source = "mesh";
    im.scene.skin.mesh = skin_file;
  } else {
    std::fprintf(stderr,
                 "leman: warning: the imported mesh is not a closed manifold (%s): it is kept in %s for "
                 "reference, and the scene will generate its skin from the muscles you add\n",
                 im.skin_problem->c_str(), skin_file.c_str());
  }
  model::save_scene(out, model::parse_scene(model::scene_to_json(im.scene), "import-model", parent_dir(out), false));
  std::fprintf(stderr, "imported %zu joints and a %ld-vertex mesh into %s\n", im.scene.skeleton.joints.size(),
               long(im.skin.vertices.rows()), out.c_str());
  return 0;
}

int cmd_import_bvh(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"new", "scale", "every", "scene", "map", "out"}, {"help"});
  if (a.has("help")) {
    std::cout << "leman import-bvh BVH --new OUT [--scale S] [--every N]\n"
                 "leman import-bvh BVH --scene SCENE --map MAP --out OUT\n"
                 "  Creates the scene OUT from a BVH file: its hierarchy as the skeleton (rotation\n"
                 "  channels become DOFs in the file's order, the root's position channels its\n"
                 "  translation), one key posture every N frames (default 4), and an ellipsoid\n"
                 "  muscle on every bone so a skin can be generated. S converts file units to\n"
                 "  metres (default 1; CMU conversions: 0.056, centimetre files: 0.01).\n"
                 "  With --scene and --map the motion is retargeted onto SCENE's skeleton instead:\n"
                 "  MAP is {\"joints\": {\"<bvh joint>\": \"<scene joint>\", ...}, \"scale\": S,\n"
                 "  \"every\": N}; each mapped joint turns as its BVH joint does from the BVH rest\n"
                 "  pose, fitted to its own DOFs and limits; bone lengths stay the scene's; the\n"
                 "  key postures replace the scene's and OUT is written.\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("import-bvh takes exactly one BVH file");
  if (a.has("scene") || a.has("map")) {
    if (a.has("new")) throw Usage("--new and --scene do not go together");
    if (a.has("scale") || a.has("every")) throw Usage("with --scene, scale and every go in the map file");
    const model::Bvh bvh = model::read_bvh(a.pos[0]);
    for (const auto& w : bvh.warnings) std::fprintf(stderr, "leman: warning: %s\n", w.c_str());
    const model::Scene target = model::load_scene(a.get("scene"));
    const std::string map_path = a.get("map");
    const model::RetargetMap map = model::parse_retarget_map(read_file(map_path), map_path);
    const std::string out = a.get("out");
    const model::Scene s = model::retarget_bvh(bvh, target, map);
    model::save_scene(out, s);
    std::fprintf(stderr, "retargeted %d frames onto %zu mapped joints (%zu key postures, %.2f s) into %s\n",
                 bvh.frames, map.joints.size(), s.animation.keys.size(), s.animation.duration(), out.c_str());
    return 0;
  }
  model::BvhImport opt;
  if (a.has("scale")) opt.scale = parse_number(a.get("scale"), "--scale");
  if (opt.scale <= 0) throw Usage("--scale must be positive");
  if (a.has("every")) opt.every = parse_int(a.get("every"), "--every", 1, 100000);
  const std::string out = a.get("new");
  const model::Bvh bvh = model::read_bvh(a.pos[0]);
  for (const auto& w : bvh.warnings) std::fprintf(stderr, "leman: warning: %s\n", w.c_str());
  std::string name = out.substr(out.find_last_of('/') == std::string::npos ? 0 : out.find_last_of('/') + 1);
  if (name.size() > 5 && name.substr(name.size() - 5) == ".json") name.resize(name.size() - 5);
  const model::Scene s = model::scene_from_bvh(bvh, opt, name);
  model::save_scene(out, s);
  std::fprintf(stderr, "imported %zu joints, %d frames at %.4g s (%zu key postures, %.2f s) into %s\n",
               s.skeleton.joints.size(), bvh.frames, bvh.frame_time, s.animation.keys.size(),
               s.animation.duration(), out.c_str());
  return 0;
}

int cmd_soak(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"frames", "seed", "key-every"}, {"help", "json"});
  if (a.has("help")) {
    std::cout << "leman soak SCENE [--frames N] [--seed S] [--key-every SECONDS] [--json]\n"
                 "  Replaces the animation by random key postures (every DOF uniform within its\n"
                 "  limits, random ease) every SECONDS (default 0.5), bakes N frames (default 3000)\n"
                 "  without writing them, and reports the penetration against the half-voxel bar,\n"
                 "  frame times and the resident memory sampled through the run. S seeds the\n"
                 "  postures (default 1).\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("soak takes exactly one SCENE");
  SoakOptions opt;
  if (a.has("frames")) opt.frames = parse_int(a.get("frames"), "--frames", 1, 1000000);
  if (a.has("seed")) opt.seed = uint64_t(parse_int(a.get("seed"), "--seed", 0, 2147483647));
  if (a.has("key-every")) {
    opt.key_every = parse_number(a.get("key-every"), "--key-every");
    if (!(opt.key_every >= 0.05 && opt.key_every <= 60)) throw Usage("--key-every must be within [0.05, 60] seconds");
  }
  opt.progress = stderr_progress;
  const auto r = run_soak(model::load_scene(a.pos[0]), opt);
  if (a.has("json")) {
    std::cout << r.dump(2) << "\n";
  } else {
    std::printf("soak  %d frames of %d random key postures, %ld skin vertices\n", r["frames"].get<int>(),
                r["keys"].get<int>(), r["vertices"].get<long>());
    std::printf("  penetration  max %.2f mm (frame %d), %d frames over the %.2f mm bar, %d non-finite\n",
                1e3 * r["max_penetration"].get<double>(), r["worst_frame"].get<int>(),
                r["frames_over_bar"].get<int>(), 1e3 * r["penetration_bar"].get<double>(),
                r["nonfinite_frames"].get<int>());
    std::printf("               pinned skin %.2f mm inside at most (pins hold it to its link)\n",
                1e3 * r["max_pinned_penetration"].get<double>());
    std::printf("  memory       %.1f MiB after the rig, %.1f MiB settled, %.1f MiB at the end (%+.1f MiB)\n",
                r["rss_mib_after_rig"].get<double>(), r["rss_mib_settled"].get<double>(),
                r["rss_mib_end"].get<double>(), r["rss_growth_mib"].get<double>());
    std::printf("  time         %.1f ms per frame (median), %.1f s in all\n", r["median_frame_ms"].get<double>(),
                r["wall_seconds"].get<double>());
  }
  return 0;
}

int cmd_bench(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"scene", "repeats", "vertices", "dt", "iterations"}, {"help", "json"});
  if (a.has("help")) {
    std::cout << "leman bench [implicit|sim|all] [--scene SCENE] [--repeats N] [--vertices N[,N...]]\n"
                 "            [--dt S] [--iterations K] [--json]\n"
                 "  implicit: value+gradient queries per second at the skin vertices, 1 and 2 threads\n"
                 "  sim: skin simulation steps per second (time step S, default 1/60 s) and the\n"
                 "  forces / solve / constraints split, at K iterations per step (default: the\n"
                 "  scene's simulation.iterations). --vertices re-meshes the skin to about each\n"
                 "  count first (e.g. 5000,20000,100000) and measures each.\n"
                 "  The scene defaults to data/characters/arm.json; figures are medians of N runs.\n";
    return 0;
  }
  if (a.pos.size() > 1) throw Usage("bench takes at most one benchmark name");
  BenchOptions opt;
  if (!a.pos.empty()) opt.what = a.pos[0];
  opt.scene = a.has("scene") ? a.get("scene") : std::string(LEMAN_DATA_DIR) + "/characters/arm.json";
  if (a.has("repeats")) opt.repeats = parse_int(a.get("repeats"), "--repeats", 1, 1000);
  opt.json = a.has("json");
  if (a.has("dt")) opt.dt = parse_number(a.get("dt"), "--dt");
  if (a.has("iterations")) opt.iterations = parse_int(a.get("iterations"), "--iterations", 1, 1000);
  if (a.has("vertices")) {
    const std::string list = a.get("vertices");
    size_t start = 0;
    while (start <= list.size()) {
      const size_t comma = std::min(list.find(',', start), list.size());
      opt.vertices.push_back(parse_int(list.substr(start, comma - start), "--vertices", 500, 2000000));
      start = comma + 1;
    }
  }
  run_bench(opt);
  return 0;
}

}  // namespace

int run_cli(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" ||
      std::string(argv[1]) == "help") {
    std::cout << kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  std::signal(SIGINT, on_interrupt);
  std::signal(SIGTERM, on_interrupt);
  try {
    if (cmd == "info") return cmd_info(argc, argv);
    if (cmd == "bake") return cmd_bake(argc, argv);
    if (cmd == "run") return cmd_run(argc, argv);
    if (cmd == "render") return cmd_render(argc, argv);
    if (cmd == "bench") return cmd_bench(argc, argv);
    if (cmd == "refine") return cmd_refine(argc, argv);
    if (cmd == "view") return cmd_view(argc, argv);
    if (cmd == "plot") return cmd_plot(argc, argv);
    if (cmd == "soak") return cmd_soak(argc, argv);
    if (cmd == "import-model") return cmd_import_model(argc, argv);
    if (cmd == "import-bvh") return cmd_import_bvh(argc, argv);
    std::cerr << "leman: unknown command '" << cmd << "'\n\n" << kUsage;
    return 2;
  } catch (const Usage& e) {
    std::cerr << "leman " << cmd << ": " << e.what() << " (see leman " << cmd << " --help)\n";
    return 2;
  } catch (const Error& e) {
    std::cerr << "leman " << cmd << ": error: " << e.what() << "\n";
    return 1;
  } catch (const Cancelled&) {
    std::cerr << "leman " << cmd << ": cancelled\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "leman " << cmd << ": internal error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace leman::app
