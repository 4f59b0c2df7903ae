// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// A simulation skin from any mesh a model file holds: closed (alpha-wrapped when the mesh is
// open or in pieces), remeshed to the scene's edge length, and bound to the skeleton through
// tissue anchors carried over from the file's skin weights.
#pragma once
#include <string>

#include "core/progress.h"
#include "document/scene.h"
#include "formats/model_rig.h"
#include "mesh/closest.h"

namespace leman::model {

struct ClosedSkinOptions {
  double edge_length = 0.01;  ///< target edge length of the skin (m)
  bool keep_mesh = false;     ///< a mesh that is already one closed manifold is kept as it is
  double max_faces = 1.0e6;   ///< work bound of the wrap (mesh::WrapOptions::max_faces)
  /// Radius of the wrap's carving ball (m): gaps narrower than this are sealed over. 0: from the
  /// edge length (wrap_options_for_edge_length).
  double wrap_alpha = 0;
  ProgressFn progress;
};

struct ClosedSkin {
  mesh::TriMesh mesh;  ///< closed, consistently oriented 2-manifold
  std::string how;     ///< what was done, for the report
  bool wrapped = false;
  double offset = 0;      ///< how far the wrap lies outside the source (m), 0 when not wrapped
  int parts_dropped = 0;  ///< pieces of the wrap apart from the largest (left out)
};

/// The skin made from `source`: one closed manifold is remeshed isotropically (or kept, with
/// keep_mesh); anything else - open, holes, several parts, non-manifold - is first alpha-wrapped
/// (mesh::alpha_wrap at wrap_options_for_edge_length(edge_length)), keeping its largest piece.
/// Throws Error when nothing closed can be made (e.g. the wrap would pass max_faces).
ClosedSkin closed_skin(const mesh::TriMesh& source, const ClosedSkinOptions& options);

/// Contacts in the bind pose (a thumb resting on a thigh) make a wrap fuse parts that the
/// skeleton moves apart. This cuts them: skin triangles whose vertices' dominant joints (from
/// the nearest point of `source`) lie `min_hops` or more joints apart in the skeleton are
/// removed, each hole left is closed by a fan, and the result is remeshed to `edge_length`.
/// A skin vertex's joint is looked up `inset` inside it (along its normal), where its own part
/// is nearest (the wrap lies its offset outside the source; 2 x offset suits).
/// Returns the number of holes closed (0, and `skin` unchanged, when there is nothing to cut or
/// the cut would not give one closed manifold).
int cut_contacts(mesh::TriMesh& skin, const mesh::TriMesh& source, const SkinWeights& weights,
                 const Skeleton& skeleton, double edge_length, double inset, int min_hops = 4);

/// The skin's layers: each vertex tied by connective tissue to the joint that carries the
/// nearest part of the source mesh most (its dominant skin weight, carried over by
/// transfer_layers, from `inset` inside each vertex as in cut_contacts), its anchor at its own
/// rest position in that joint's frame; fat and tissue the scene's defaults; no pins. A joint
/// keeps only its largest connected patch of skin; stray patches go to their neighbours' joint.
/// The skin is reordered spatially first.
SkinRest skin_layers_from_weights(const Scene& scene, const mesh::TriMesh& source,
                                  const SkinWeights& weights, mesh::TriMesh skin, double inset);

}  // namespace leman::model
