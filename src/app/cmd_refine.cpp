// `leman refine`: a finer skin with every layer carried over.
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "app/args.h"
#include "app/subcommands.h"
#include "document/refine.h"
#include "document/rig_build.h"
#include "document/scene_io.h"

namespace leman::app {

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
  const std::string out = output_path(a, "out", {path});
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

}  // namespace leman::app
