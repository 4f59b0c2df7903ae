// The Rig: what the slow path derives from a Scene - muscle level sets, the skin's rest mesh
// and its per-vertex fat, tissue anchors and pins. Rebuilt after edits; read by the simulation.
#pragma once
#include <optional>
#include <vector>

#include "core/progress.h"
#include "implicit/level_set.h"
#include "implicit/union_query.h"
#include "mesh/tri_mesh.h"
#include "model/scene.h"

namespace leman::model {


/// What a spanning muscle needs to follow its origin and insertion.
struct SpanRig {
  int insertion_link = -1;
  Vec3 origin_local, insertion_local;  ///< in the origin / insertion link frames
  Vec3 rest_origin, rest_axis;         ///< world, rest pose (axis unit, origin -> insertion)
  double rest_length = 1;
  double activation = 0;
  Iso3 rest_origin_link = Iso3::Identity();  ///< the origin link's rest world transform
  Iso3 rest_frame = Iso3::Identity();        ///< the muscle's world frame at rest
};

struct Rig {
  std::vector<implicit::LevelSet> muscle_sets;  ///< one per Scene::muscles entry, own rest frame
  std::vector<int> muscle_link;                 ///< joint index carrying each muscle
  std::vector<Iso3> muscle_local;               ///< link_from_muscle
  std::vector<std::optional<SpanRig>> muscle_span;  ///< set for spanning muscles
  SkinRest skin;
  mesh::CleanReport skin_clean;
  double voxel_size = 0;

  /// World placement of every muscle for the given joint transforms: rigid with its link, or, for
  /// a spanning muscle, following its origin -> insertion axis, stretched by L/L0 along it and
  /// scaled by 1/sqrt(L/L0) across it (volume kept).
  /// `activations` (one per muscle, e.g. Scene::activations_at) override the spans' own.
  std::vector<Aff3> muscle_transforms(const std::vector<Iso3>& joints,
                                      const std::vector<double>* activations = nullptr) const;
  /// The union query with the muscles placed for the given joint transforms.
  implicit::UnionQuery muscles_at(const std::vector<Iso3>& joints,
                                  const std::vector<double>* activations = nullptr) const;
};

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

/// Applies paint strokes to a per-vertex attribute of a mesh (rest positions): add / subtract the
/// stroke's amount with a smooth falloff (never below 0), or smooth toward the neighbours' mean.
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
