// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// A muscle layer made from a skinned mesh: a superquadric per deforming bone, filling the part
// of the skin its weights own, and a spanning muscle where the weights of a bone and its
// parent's blend across their joint; every muscle inside the skin by the fat thickness.
#pragma once
#include <vector>

#include "document/scene.h"
#include "formats/model_rig.h"

namespace leman::model {

struct MuscleFitOptions {
  double fat = 0.005;      ///< every muscle stays this far inside the skin (m)
  double voxel = 0.003;    ///< the level sets' voxel (m): no semi-axis below 2 voxels
  double crossing = 0.2;   ///< a source vertex weighted at least this on a joint and on its
                           ///< parent lies in the region a spanning muscle fills
  int min_points = 8;      ///< fewest skin vertices a joint must own to get a muscle
};

struct MuscleFitReport {
  int rigid = 0;     ///< muscles on one link
  int spanning = 0;  ///< muscles across a joint
  int skipped = 0;   ///< joints that own too little skin, or whose muscle would be too thin
};

/// Muscles for `skin` (closed, rest pose, its anchor_link the dominant joint of each vertex, as
/// skin_layers_from_weights makes it) over `skeleton`, using the file's `weights` on `source` for
/// the joints' blend regions. Each joint's skin vertices give a box by principal axes
/// (3rd-97th percentiles); the superquadric (e1 0.8, e2 1) in it is then shrunk axis by axis until
/// sample points over its whole surface lie at least the fat thickness (plus half a voxel) inside
/// the skin. A joint left with nothing gets no muscle; a skeleton left with none gets one muscle
/// fitted to the whole skin on the root.
std::vector<Muscle> fit_muscles(const Skeleton& skeleton, const SkinRest& skin, const mesh::TriMesh& source,
                                const SkinWeights& weights, const MuscleFitOptions& options,
                                MuscleFitReport* report = nullptr);

}  // namespace leman::model
