// `leman bake` and `leman run`: simulating the animation into a folder, and scripts of commands
// (whose bake commands bake the same way).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include "app/args.h"
#include "app/bake_folder.h"
#include "app/render_scene.h"
#include "app/subcommands.h"
#include "core/files.h"
#include "document/bake.h"
#include "document/commands.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "formats/gltf.h"
#include "mesh/obj_io.h"
#include "ui/png.h"

namespace leman::app {
namespace {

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

// Where a stopped bake stands, from what it left in `out`: bake.json lists the frames kept, and
// resume.bin is there when --resume can go on from them.
std::string stop_message(const model::Scene& s, const std::string& out, double fps, int frames) {
  const int total = frames > 0 ? frames : model::default_frame_count(s, fps > 0 ? fps : s.simulation.fps);
  std::string kept = "with nothing to resume from";
  if (std::filesystem::exists(join_path(out, "resume.bin"))) {
    size_t done = 0;
    try {
      done = nlohmann::json::parse(read_file(join_path(out, "bake.json")))["frames"].size();
    } catch (const std::exception&) {
    }
    kept = "after " + std::to_string(done) + " of " + std::to_string(total) + " frames (in " + out + ")";
  }
  return "stopped by " + signal_name(stop_signal()) + " " + kept;
}

void bake_into(const model::Scene& s, const std::string& out, double fps, int frames, const std::string& reference,
               const Formats& formats, const std::string& contact_sheet_png, bool resume,
               const std::string& scene_file) {
  const auto t0 = std::chrono::steady_clock::now();
  const model::Rig rig = model::build_rig(s, stderr_progress);
  warn_about_skin(rig);
  const double rig_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  model::BakeOptions opt;
  opt.out_dir = out;
  opt.fps = fps;
  opt.frames = frames;
  // METIS (the solver's ordering, while the simulation is set up) traps signals itself and puts
  // our handlers back as one-shot System V handlers: a second SIGTERM would then kill the bake
  // before it writes resume.bin. Arming them again at every frame keeps "stop after the frame".
  opt.progress = [](double f, const std::string& stage) {
    stop_on_signals();
    return stderr_progress(f, stage);
  };
  opt.reference_dir = reference;
  opt.write_obj = formats.obj || !reference.empty();
  opt.write_ply = formats.ply;
  opt.resume = resume;
  if (!scene_file.empty()) {
    char* full = ::realpath(scene_file.c_str(), nullptr);
    opt.scene_file = full ? std::string(full) : scene_file;
    std::free(full);
  }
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
    model::GlbOptions glb;
    glb.compress = formats.compress;
    model::GlbReport report;
    model::write_glb(join_path(out, "skin.glb"), s, rig, baked, glb, &report);
    if (formats.compress)
      std::fprintf(stderr, "wrote %s (quantised morph targets: largest position error %.3g mm)\n",
                   join_path(out, "skin.glb").c_str(), 1e3 * report.max_quantisation_error);
    else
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
  {
    const model::CheckBars bars;
    int self = 0, self_frames = 0;
    double surface = 0, rest = 0;
    for (const auto& f : r.frames) {
      self = std::max(self, f.self_intersections);
      self_frames += f.self_intersections > 0;
      surface = std::max(surface, f.surface_penetration);
      if (f.still && f.still_for >= bars.settle - 1e-9) rest = std::max(rest, f.rest_motion);
    }
    std::fprintf(stderr,
                 "joint checks: self-intersections %d at most (%d frames with any), surface penetration %.3g mm at "
                 "most, rest motion %.3g mm per frame at most once still for %.1f s\n",
                 self, self_frames, 1e3 * surface, 1e3 * rest, bars.settle);
  }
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

}  // namespace

void do_bake(const model::Scene& s, const std::string& out, double fps, int frames, const std::string& reference,
             const Formats& formats, const std::string& contact_sheet_png, bool resume,
             const std::string& scene_file) {
  check(!out.empty(), "bake: the output folder is empty; name one (nothing is written into the current folder unasked)");
  try {
    bake_into(s, out, fps, frames, reference, formats, contact_sheet_png, resume, scene_file);
  } catch (const Cancelled&) {
    throw Stopped{stop_message(s, out, fps, frames)};
  }
}

int cmd_bake(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"out", "fps", "frames", "reference", "format", "contact-sheet", "threads"},
                       {"help", "resume", "compress"});
  if (a.has("help")) {
    std::cout << "leman bake SCENE --out DIR [--fps F] [--frames N] [--reference DIR] [--format LIST]\n"
                 "           [--compress] [--contact-sheet PNG] [--resume] [--threads N]\n"
                 "  Simulates the key-posture animation and writes DIR/skin_NNNN.obj per frame and\n"
                 "  DIR/bake.json (settings and per-frame time, max_penetration, max_fat_violation,\n"
                 "  steps, ms, finite). Progress goes to stderr; Ctrl-C stops after the current frame\n"
                 "  with the frames so far and their bake.json written, prints the command that\n"
                 "  resumes, and exits with status 130 (143 after SIGTERM).\n"
                 "  --reference DIR compares every frame with the same frame of another bake (e.g.\n"
                 "  the low-resolution one) and records the mean surface distance in bake.json.\n"
                 "  --format obj,ply,glb,pc2 chooses the outputs (default obj): per-frame OBJ / PLY\n"
                 "  skins, DIR/skin.glb (glTF 2.0: the skeleton as a glTF skin with animated joints,\n"
                 "  the skin mesh bound to it with one morph target per frame named frame_NNNN, so\n"
                 "  that it lands on the baked positions at every frame; the muscles riding their\n"
                 "  links) and DIR/skin.pc2 with DIR/skin_rest.obj (point cache).\n"
                 "  --compress (with glb) stores the morph targets' position offsets as 16-bit\n"
                 "  integers (KHR_mesh_quantization, required by the file) and no normal targets:\n"
                 "  about a third of the size; the largest position error is printed (well under\n"
                 "  0.01 mm for the bundled arm).\n"
                 "  --contact-sheet PNG renders 12 frames evenly through the bake into one picture.\n"
                 "  --resume continues a bake stopped by Ctrl-C / SIGTERM in DIR (same scene and\n"
                 "  options): the result is the same as an uninterrupted bake.\n"
                 "  --threads N uses at most N threads (default: all cores); the frames are the same\n"
                 "  whatever N.\n";
    return 0;
  }
  const std::string path = one_scene(a, "bake");
  const std::string out = output_path(a, "out", {path});
  const double fps = a.has("fps") ? parse_number(a.get("fps"), "--fps") : 0;
  if (a.has("fps") && (fps <= 0 || fps > 1000)) throw Usage("--fps must be within (0, 1000]");
  const int frames = a.has("frames") ? parse_int(a.get("frames"), "--frames", 1, 1000000) : 0;
  Formats formats = a.has("format") ? parse_formats(a.get("format")) : Formats{};
  formats.compress = a.has("compress");
  if (formats.compress && !formats.glb) throw Usage("--compress applies to the glb output: add glb to --format");
  std::unique_ptr<tbb::global_control> threads;
  if (a.has("threads")) {
    const int n = parse_int(a.get("threads"), "--threads", 0, 4096);
    if (n > 0) threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, size_t(n));
  }
  try {
    do_bake(model::load_scene(path), out, fps, frames, a.has("reference") ? a.get("reference") : "", formats,
            a.has("contact-sheet") ? a.get("contact-sheet") : "", a.has("resume"), path);
  } catch (Stopped& e) {
    // The same command line again, with --resume when the bake kept frames to go on from.
    std::vector<std::string> again(argv, argv + argc);
    const bool resumable = std::filesystem::exists(join_path(out, "resume.bin"));
    if (resumable && !a.has("resume")) again.push_back("--resume");
    if (!resumable) again.erase(std::remove(again.begin(), again.end(), std::string("--resume")), again.end());
    e.message += (resumable ? "; resume with: " : "; start again with: ") + shell_words(again);
    throw;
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
  const std::string save = a.has("save") ? output_path(a, "save", {script}) : "";
  model::run_script(doc, read_file(script), script);
  if (!save.empty()) model::save_scene(save, doc.scene());
  return 0;
}

}  // namespace leman::app
