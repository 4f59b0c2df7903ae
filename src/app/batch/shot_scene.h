// The scene a shot bakes: its scene file with the shot's motion (a BVH retargeted onto it, or its
// own key postures), started at the shot's first frame, at the shot's fps and substeps; and the
// check of every shot of a manifest against the files it names, before anything runs.
#pragma once
#include <map>
#include <string>
#include <vector>

#include "app/batch/manifest.h"
#include "document/scene.h"
#include "formats/bvh.h"

namespace leman::app {

/// Files already read while checking or preparing shots, by absolute path (shots often share a
/// scene or a BVH).
struct ShotFiles {
  std::map<std::string, model::Scene> scenes;
  std::map<std::string, model::Bvh> bvhs;
};

/// The shot's scene before any refine: the motion applied, time 0 at the shot's first frame,
/// simulation.fps and substeps set. Throws Error naming the file and what is wrong.
model::Scene shot_scene(const Shot& shot, ShotFiles& files);

/// The shot's frame rate and frame count on `scene` (as shot_scene made it).
double shot_fps(const Shot& shot, const model::Scene& scene);
int shot_frame_count(const Shot& shot, const model::Scene& scene);

/// The animation of `scene` from time `t0` on, as a new animation starting at 0: a key at 0
/// holds the posture (and keyed activations) at t0, the later keys follow, shifted by -t0. The
/// curve up to the first later key is re-interpolated from that new key.
model::Animation animation_from(const model::Scene& scene, double t0);

/// The BVH frames [first, first + count) (clipped to its end) as a BVH of their own.
model::Bvh bvh_frames(const model::Bvh& bvh, int first, int count);

/// Every shot of `manifest` prepared as far as it can be without building a rig: the scene
/// read, the motion retargeted, the frame range checked against it. Returns each shot's frame
/// rate and frame count; throws one Error listing every broken shot ("<manifest>: shot '<name>':
/// <key>:
/// ...", one per line) so nothing runs when any is wrong.
struct ShotTiming {
  double fps = 0;
  int frames = 0;
};
std::vector<ShotTiming> check_shots(const Manifest& manifest);

}  // namespace leman::app
