// The `leman` command line: the usage text and the dispatch to the subcommands (subcommands.h).
// Every failure prints one clear message and exits non-zero.
#include "app/cli.h"

#include <iostream>
#include <set>
#include <string>

#include "app/args.h"
#include "app/subcommands.h"
#include "core/progress.h"

namespace leman::app {
namespace {

const char* kUsage = R"(leman - layered elastic characters: skeleton, muscles, fat, sliding skin

usage: leman <command> [options]
       leman --version

commands:
  info [SCENE] [--json]               what the scene holds: joints, muscles and volumes,
                                      skin size, animation length (no SCENE: the sample
                                      arm, and where the samples are)
  run SCENE --script FILE [--save OUT]
                                      apply a script of commands (one JSON object per line)
  bake SCENE --out DIR [--fps F] [--frames N] [--reference DIR] [--format obj,ply,glb,pc2] [--resume]
       [--threads N] [--compress]
                                      simulate the animation; write DIR/skin_NNNN.obj (or
                                      .ply, skin.glb, skin.pc2) and DIR/bake.json
  render SCENE --time T --out PNG [--bake DIR] [--size WxH] [--skin-alpha A] [...]
                                      an offscreen picture of skin, muscles and bones at time T
  bench [implicit|sim|sculpt|all] [--scene SCENE] [--repeats N] [--json]
                                      timing statistics (medians) of the hot paths
  batch MANIFEST --out DIR [--local J | --slurm [...]] [--check]
  batch status DIR [--json]           many shots, each an ordinary bake into DIR/<shot>/, here
                                      J at once or as a Slurm job array; and their state
  refine SCENE (--factor K | --edge-length L) --out OUT [--loop] [--json]
                                      a new scene whose skin is finer (about K^2 the
                                      vertices), every layer carried over
  plot BAKE_DIR --out PNG             the bake's per-frame statistics as a picture
  check BAKE_DIR [--scene SCENE]      the skin's joint checks on every frame of a bake (or of
                                      another tool's OBJ sequence): self-intersections, triangles
                                      inside muscles, motion while the posture is still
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

Ctrl-C (SIGINT) or SIGTERM stops bake, render, refine, batch and the other long commands cleanly;
they say how to go on and exit with 130 (143 after SIGTERM).
Run `leman <command> --help` for details. Formats: docs/scene-format.md, docs/commands.md,
docs/batch.md.
)";

// Long work stopped by a signal: the message, then the process ends by that signal (exit status
// 130 after Ctrl-C, 143 after SIGTERM). Without a signal (a cancel from elsewhere) it exits 1.
int stopped(const std::string& cmd, const std::string& message) {
  end_progress_line();
  const int sig = stop_signal();
  std::cerr << "leman " << cmd << ": " << message << "\n";
  if (sig == 0) return 1;
  end_by_signal(sig);
}

}  // namespace

int run_cli(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" ||
      std::string(argv[1]) == "help") {
    std::cout << kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  if (cmd == "--version" || cmd == "version") {
    std::cout << "leman " << LEMAN_VERSION << "\n";
    return 0;
  }
  // The commands that stop cleanly on Ctrl-C / SIGTERM (after a frame, before writing) catch the
  // signals; the others (info, plot, bench, import-bvh) do not look for a stop request, so they
  // keep the default and end at once.
  static const std::set<std::string> kStoppable = {"bake", "run",  "render", "refine",      "check",
                                                   "soak", "view", "batch",  "import-model"};
  if (kStoppable.count(cmd)) stop_on_signals();
  try {
    if (cmd == "info") return cmd_info(argc, argv);
    if (cmd == "bake") return cmd_bake(argc, argv);
    if (cmd == "run") return cmd_run(argc, argv);
    if (cmd == "render") return cmd_render(argc, argv);
    if (cmd == "bench") return cmd_bench(argc, argv);
    if (cmd == "batch") return cmd_batch(argc, argv);
    if (cmd == "refine") return cmd_refine(argc, argv);
    if (cmd == "view") return cmd_view(argc, argv);
    if (cmd == "plot") return cmd_plot(argc, argv);
    if (cmd == "check") return cmd_check(argc, argv);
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
  } catch (const Stopped& e) {
    return stopped(cmd, e.message);
  } catch (const Cancelled&) {
    return stopped(cmd, stop_signal()
                            ? "stopped by " + signal_name(stop_signal()) + " before it finished"
                            : "cancelled");
  } catch (const std::exception& e) {
    std::cerr << "leman " << cmd << ": internal error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace leman::app
