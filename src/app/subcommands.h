// The `leman` subcommands, one function each (argv[1] is the subcommand): they return the exit
// code and throw Usage for a bad command line, Error for bad input.
#pragma once
#include <string>

#include "document/scene.h"

namespace leman::app {

int cmd_info(int argc, char** argv);
int cmd_run(int argc, char** argv);
int cmd_bake(int argc, char** argv);
int cmd_check(int argc, char** argv);
int cmd_refine(int argc, char** argv);
int cmd_render(int argc, char** argv);
int cmd_plot(int argc, char** argv);
int cmd_view(int argc, char** argv);
int cmd_import_model(int argc, char** argv);
int cmd_import_bvh(int argc, char** argv);
int cmd_soak(int argc, char** argv);
int cmd_bench(int argc, char** argv);
int cmd_batch(int argc, char** argv);

/// `leman info` on a model file for import-model (not a scene): its meshes, units and the
/// animations --animation can pick.
int info_model_file(const std::string& path);

/// The outputs of a bake besides bake.json.
struct Formats {
  bool obj = true, ply = false, glb = false, pc2 = false;
  bool compress = false;  ///< glb: quantised morph targets (formats/gltf.h GlbOptions::compress)
};

/// `leman bake` on a loaded scene (also what a script's bake command runs): builds the rig,
/// bakes into `out`, writes the chosen exports and bake.json (naming `scene_file`, when given, for
/// `leman check`), and prints the summary.
void do_bake(const model::Scene& s, const std::string& out, double fps, int frames, const std::string& reference = "",
             const Formats& formats = {}, const std::string& contact_sheet_png = "", bool resume = false,
             const std::string& scene_file = "");

}  // namespace leman::app
