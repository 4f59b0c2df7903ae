// Baking: simulate the key-posture animation frame by frame, write the skin per frame and the
// run's statistics (bake.json).
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "core/progress.h"
#include "document/scene.h"
#include "document/skin_checks.h"
#include "rig/rig.h"
#include "sim/skin_sim.h"

namespace leman::model {

struct BakeOptions {
  std::string out_dir;       ///< where skin_NNNN.obj and bake.json go; empty writes nothing
  double fps = 0;            ///< 0: the scene's simulation.fps
  int frames = 0;            ///< 0: enough frames to cover the animation
  /// A bake of the same animation (e.g. at another resolution): each frame's skin is compared
  /// with its skin_NNNN.obj (mean surface distance, both ways) and the numbers go to bake.json.
  std::string reference_dir;
  /// The scene's file, recorded in bake.json so `leman check` finds it (may be empty).
  std::string scene_file;
  /// Continue an interrupted bake in out_dir: its bake.json and resume.bin (written when a bake
  /// is cancelled) give the frames done and the simulation state; the result is the same as an
  /// uninterrupted bake. Throws Error when they are missing or belong to another scene or options.
  bool resume = false;
  bool write_obj = true;     ///< DIR/skin_NNNN.obj per frame
  bool write_ply = false;    ///< DIR/skin_NNNN.ply per frame (binary)
  ProgressFn progress;       ///< fraction of frames done; return false to cancel
  /// Called after each frame with its index, time and skin positions.
  std::function<void(int, double, const Positions&)> on_frame;
};

struct FrameStats {
  double time = 0;
  double max_penetration = 0;         ///< free skin vertices (the bar applies to these)
  double max_pinned_penetration = 0;  ///< pinned vertices (held by their link, not simulated)
  double max_fat_violation = 0;
  int steps = 0;
  double ms = 0;
  /// Breakdown of ms (StepReport's): constraints without self-collision, self and strain 0 when off.
  double ms_forces = 0, ms_solve = 0, ms_constraints = 0, ms_self = 0, ms_strain = 0;
  bool finite = true;
  // The joint checks (document/skin_checks.h) of the frame's skin.
  int self_intersections = 0;           ///< triangle pairs through each other (exact)
  double surface_penetration = 0;       ///< deepest point of a free skin triangle inside a muscle (m)
  double pinned_surface_penetration = 0;
  double stretch = 0;                   ///< largest area of a free skin triangle over its rest area
  bool still = false;                   ///< every DOF and activation as in the frame before
  double still_for = 0;                 ///< s the posture has been still at this frame (0 if moving)
  double rest_motion = -1;              ///< largest vertex motion since the frame before when still (m), else -1
  double reference_mean = -1;  ///< mean distance to the reference frame's surface (m), -1 if none
  double reference_max = -1;   ///< largest vertex distance to it, both ways (m)
};

struct BakeResult {
  std::vector<FrameStats> frames;
  double fps = 0;
  double dt = 0;
  double rig_ms = 0;    ///< building level sets and skin
  double setup_ms = 0;  ///< preparing (factorising) the solver and settling
  double total_ms = 0;
  long vertices = 0, triangles = 0;
  double voxel_size = 0;
  std::string reference_dir;
  std::string scene_file;
  double mean_step_ms() const;
};

/// Frame count that covers the animation at `fps` (at least 1).
int default_frame_count(const Scene& scene, double fps);

/// Runs the bake on a built rig. Throws Error for bad options or unwritable output, Cancelled
/// when progress asks to stop (frames written so far stay, bake.json is written for them, and
/// resume.bin holds what `resume` needs to continue).
BakeResult bake(const Scene& scene, const Rig& rig, const BakeOptions& options);

/// bake.json text: the run's settings and per-frame statistics.
std::string bake_json(const Scene& scene, const BakeResult& result);

}  // namespace leman::model
