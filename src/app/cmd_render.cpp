// `leman render`: offscreen pictures at a time, of baked frames, or around the character.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>

#include "app/args.h"
#include "app/bake_folder.h"
#include "app/render_scene.h"
#include "app/subcommands.h"
#include "core/numbers.h"
#include "document/bake.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "ui/png.h"

namespace leman::app {
namespace {

constexpr double kMaxTime = 1e7;  // s: the longest time any input may name

std::string numbered(const std::string& prefix, long i) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "_%04ld.png", i);
  std::string p = prefix;
  if (p.size() > 4 && p.substr(p.size() - 4) == ".png") p.resize(p.size() - 4);
  return p + buf;
}

}  // namespace

int cmd_render(int argc, char** argv) {
  const Args a = parse(argc, argv, 2,
                       {"time", "out", "bake", "size", "skin-alpha", "yaw", "pitch", "turntable", "frames", "focus"},
                       {"help", "no-bones", "no-muscles", "wireframe"});
  if (a.has("help")) {
    std::cout << "leman render SCENE --time T --out PNG [--bake DIR] [--size WxH] [--skin-alpha A]\n"
                 "             [--yaw DEG] [--pitch DEG] [--no-bones] [--no-muscles] [--wireframe]\n"
                 "             [--turntable N] [--frames A:B] [--focus JOINT[:RADIUS]]\n"
                 "  Renders skin (translucent by default), muscles and bones at time T offscreen\n"
                 "  (EGL, no display needed). With --bake the skin is the baked frame nearest T;\n"
                 "  without it the skin is simulated from the start up to T (progress on stderr;\n"
                 "  Ctrl-C stops it, writes nothing and exits with status 130).\n"
                 "  --turntable N writes N pictures around the character (PNG_0000.png, ...).\n"
                 "  --frames A:B (with --bake, instead of --time) writes baked frames A to B as a\n"
                 "  PNG sequence (PNG_000A.png ... PNG_000B.png), framed alike.\n"
                 "  --focus JOINT[:RADIUS] frames the joint and RADIUS metres around it (default\n"
                 "  0.1): a close look at a bent joint.\n";
    return 0;
  }
  const std::string path = one_scene(a, "render");
  const std::string out = output_path(a, "out", {path});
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
  if (std::abs(req.yaw_deg) > 3600 || std::abs(req.pitch_deg) > 3600) throw Usage("--yaw and --pitch must be within [-3600, 3600] degrees");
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
  if (t < 0 || t > kMaxTime) throw Usage("--time must be within [0, 10000000] s");
  const model::Scene s = model::load_scene(path);
  if (a.has("focus")) {
    const std::string f = a.get("focus");
    const auto colon = f.find(':');
    const std::string name = f.substr(0, colon);
    req.focus_joint = s.skeleton.find(name);
    if (req.focus_joint < 0) throw Usage("--focus: the scene has no joint '" + name + "'");
    if (colon != std::string::npos) {
      req.focus_radius = parse_number(f.substr(colon + 1), "--focus radius");
      if (!(req.focus_radius >= 0.001 && req.focus_radius <= 100)) throw Usage("--focus radius must be within [0.001, 100] m");
    }
  }
  const model::Rig rig = model::build_rig(s, stderr_progress);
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
    // The frames up to T, counted in double and checked before they become an int.
    opt.frames = int(checked_floor(t * s.simulation.fps + 1e-9, 0, 999999, "render --time " + a.get("time") + " at " +
                                   std::to_string(s.simulation.fps) + " frames/s: the frame")) + 1;
    opt.on_frame = [&](int, double ft, const Positions& x) {
      skin = x;
      time = ft;
    };
    // A line of progress as the bake shows (its signal handlers armed again at every frame, as
    // there: METIS resets them while the solver is set up).
    const std::string stage = "simulating to t = " + a.get("time") + " s: ";
    opt.progress = [&stage](double f, const std::string& frame) {
      stop_on_signals();
      return stderr_progress(f, stage + frame);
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

}  // namespace leman::app
