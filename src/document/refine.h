// Resolution: a finer skin for the same character. The rest skin is remeshed to a smaller edge
// length (or Loop-subdivided) and every per-vertex layer is carried over by interpolation on the
// old surface, so the refined scene re-simulates the same motion with finer folds.
#pragma once
#include "core/progress.h"
#include "mesh/remesh.h"
#include "document/scene.h"
#include "rig/rig.h"

namespace leman::model {

struct RefineOptions {
  double factor = 0;       ///< edge length divided by this (about factor^2 the vertices), or
  double edge_length = 0;  ///< this target edge length (m); exactly one of the two is set
  bool loop = false;       ///< Loop subdivision instead of isotropic remeshing (factor 2^levels)
  ProgressFn progress;
};

struct RefineReport {
  long vertices_before = 0, vertices_after = 0;
  double target_edge = 0;
  mesh::MeshQuality before, after;
  double edges_within = 0;          ///< fraction of edges within [0.8, 1.33] x target
  double rest_mean_distance = 0;    ///< refined rest skin to the old one (m)
  double rest_max_distance = 0;
  double ms = 0;
};

/// The edge length that re-meshes `skin` to about `vertices` vertices: its mean edge length
/// times sqrt(its vertex count / vertices), the count going as the inverse square of the edge.
double edge_length_for_vertices(const mesh::TriMesh& skin, long vertices);

/// Largest skin the refine command produces.
constexpr long kMaxRefinedVertices = 2'000'000;

/// Interpolates every layer of `from` onto the vertices of `to` (rest pose): closest point on the
/// old surface and its barycentrics for fat, tissue and anchors (anchors as world points, then
/// re-expressed in the frame of the dominant corner's link); pins from the dominant corner.
SkinRest transfer_layers(const SkinRest& from, const mesh::TriMesh& to, const Skeleton& skeleton);

/// A copy of `scene` whose skin (source "layers") is `rig`'s skin refined. Paint strokes and pin
/// regions are folded into the layers. Throws Error for bad options or an absurd size (before any
/// work), Cancelled when progress asks to stop; `scene` is never modified.
Scene refine_scene(const Scene& scene, const Rig& rig, const RefineOptions& options,
                   RefineReport* report = nullptr);

}  // namespace leman::model
