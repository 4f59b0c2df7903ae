// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// Characters from other tools (FBX, COLLADA, glTF, X, OBJ, ... through assimp, read in a
// sandboxed child process), in one step: the skeleton at the file's bind pose and in its units,
// the file's animation as key postures, a closed skin bound by its skin weights, and a muscle
// layer fitted to the mesh.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "core/progress.h"
#include "document/scene.h"
#include "formats/model_file.h"
#include "formats/model_rig.h"
#include "formats/sandbox.h"
#include "mesh/closest.h"

namespace leman::model {

struct ModelImport {
  double scale = 0;        ///< metres per file unit; 0: the file's own (FBX UnitScaleFactor), else 1
  std::string animation;   ///< the animation to key, by name or index; empty: the file's first
  bool muscles = true;     ///< fit a muscle layer (--muscles auto); false: none (--muscles none)
  bool keep_mesh = false;  ///< bind a mesh that is one closed manifold as it is, not remeshed
  double key_rate = 30;    ///< at most this many key postures per second
  double max_wrap_faces = 1.0e6;  ///< work bound of the alpha wrap
  double wrap_alpha = 0;   ///< the wrap's alpha (m); 0: from the figure (see import_model)
  SandboxLimits limits;    ///< for the assimp read
  ModelBudget budget;      ///< what the file may hold
  ProgressFn progress;
};

struct ImportedModel {
  Scene scene;                 ///< complete: skeleton, muscles, skin layers ("layers"), keys
  mesh::TriMesh source;        ///< the file's meshes, welded, at the bind pose, metres
  std::optional<std::string> source_problem;  ///< why `source` is not one closed manifold
  std::string skin_how;        ///< how the skin was made from it
  std::string placement;       ///< how the bind pose was placed (ModelRig::placement)
  double scale = 1;            ///< metres per file unit used
  std::string scale_source;    ///< where it came from
  double height = 0;           ///< the source mesh's vertical (y) extent (m)
  double size = 0;             ///< its largest extent (m)
  double bone_distance = 0;    ///< median distance from its vertices to the nearest bone (m)
  std::vector<ModelAnimationInfo> animations;  ///< the file's animations
  int animation = -1;          ///< the one keyed (-1: none)
  int rigid_muscles = 0, spanning_muscles = 0, skipped_joints = 0;
  mesh::SurfaceDistance fit;   ///< the skin's rest vertices to the source mesh (m)
  double read_ms = 0, skin_ms = 0, muscle_ms = 0;
  std::vector<std::string> warnings;
};

/// Reads a model file through assimp in a child process (run_sandboxed, with `limits`) and
/// validates what comes back against `budget` (parse_model_bytes). Only regular files are
/// read. Throws Error "<path>: <what>" - for a crash, a hang or an allocation storm of the
/// reader too. For tests, the environment variable LEMAN_IMPORT_FAULT makes the child misbehave
/// before it reads: "crash" (SIGSEGV), "abort", "hang" (sleeps), "spin" (burns CPU), "alloc"
/// (allocates without end), "garbage" (answers bytes that are not a model).
ModelFile read_model(const std::string& path, const SandboxLimits& limits = {}, const ModelBudget& budget = {});

/// The whole import (see the header comment). Throws Error naming the file for an unreadable or
/// damaged file, bad options, or a model LEMAN cannot make a scene of.
ImportedModel import_model(const std::string& path, const ModelImport& options);

/// The height warning for a character `size` metres across its largest extent at `scale` metres
/// per unit: empty within [0.05, 20] m, else the warning naming the --scale that gives 1.7 m.
std::string size_warning(double size, double scale);

}  // namespace leman::model
