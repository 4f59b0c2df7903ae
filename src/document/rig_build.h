// Building the rig from the scene (the slow path after an edit): the muscles' level sets from
// their fields or sculpts, the skin generated from them or read from a file, and its layers
// (fat, tissue anchors, pins, paint). Reuses what an earlier build can share.
#pragma once
#include <vector>

#include "core/progress.h"
#include "document/scene.h"
#include "rig/rig.h"

namespace leman::model {

/// The muscle's own level set (rest frame) from its analytic field, with a band of `band` (m).
implicit::LevelSet build_muscle_level_set(const Muscle& m, double voxel_size, double band);

/// The band every muscle level set needs: past the fat, so skin resting on it sees a gradient.
double muscle_band(const Scene& scene);

/// Muscle i's level set as the simulation uses it: the sculpted one if any (band widened), else
/// built from its field.
implicit::LevelSet muscle_level_set(const Scene& scene, size_t i);

/// Fills the rig's muscle placement (links, local frames, spans) without building level sets;
/// enough for Rig::muscle_transforms.
void place_muscles(const Scene& scene, Rig& rig);

/// A paint stroke's weight at each of `vertices`: falloff(distance / radius), the distance being
/// to the stroke's centre, or to the polyline of its path, and to their mirrored copies.
VecX paint_weights(const PaintStroke& stroke, const Positions& vertices);

/// Applies paint strokes to a per-vertex attribute of a mesh (rest positions): add / subtract the
/// stroke's amount times its weight (never below 0), or smooth toward the neighbours' mean by
/// the amount times the weight. Throws Error when the strokes would take more than 4e9 vertex visits.
void apply_paint(const std::vector<PaintStroke>& strokes, const mesh::TriMesh& mesh, VecX& values);

/// A rig built earlier and the scene it was built from: build_rig reuses what did not change
/// (a muscle's level set when the muscle, the voxel and the band are the same; the generated skin
/// mesh when the muscles, the skeleton and the skin and fat settings are the same).
struct RigCache {
  const Scene* scene = nullptr;
  const Rig* rig = nullptr;
};

/// Builds everything the simulation needs. Throws Error (e.g. unreadable skin mesh, a mesh that is
/// not a closed manifold, muscles that give no surface); reports progress and may be cancelled.
Rig build_rig(const Scene& scene, const ProgressFn& progress = {}, const RigCache& cache = {});

}  // namespace leman::model
