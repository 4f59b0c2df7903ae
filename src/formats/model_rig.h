// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// From a model file's plain data (formats/model_file.h) to LEMAN's skeleton, a welded mesh with
// its skin weights at the bind pose, and key postures from one of the file's animations.
#pragma once
#include <string>
#include <vector>

#include "formats/model_file.h"
#include "mesh/tri_mesh.h"
#include "rig/animation.h"
#include "rig/skeleton.h"

namespace leman::model {

struct ModelRigOptions {
  double scale = 1;      ///< metres per file unit (already resolved from the file or the user)
  int animation = -1;    ///< index into ModelFile::animations to key; -1: none
  double key_rate = 30;  ///< at most this many key postures per second of animation
};

/// Per-vertex skin weights in compressed rows: vertex v's joints are joint[start[v]..start[v+1]).
struct SkinWeights {
  std::vector<int> start = {0};
  std::vector<int> joint;      ///< skeleton joint index
  std::vector<double> weight;  ///< normalised to sum 1 per vertex
  /// The joint with the largest weight on vertex v.
  int dominant(long v) const;
  /// Weight of joint j on vertex v (0 when it has none).
  double of(long v, int j) const;
};

struct ModelRig {
  Skeleton skeleton;
  mesh::TriMesh mesh;  ///< every triangle mesh placed at the bind pose, welded by position, metres
  SkinWeights weights;  ///< one row per mesh vertex
  Animation animation;  ///< key postures of the chosen animation (empty without one)
  /// How the bind pose was placed: "offset matrices, meshes in their nodes' frames",
  /// "offset matrices, meshes as stored" or "node transforms (no bones)".
  std::string placement;
  std::vector<std::string> warnings;
};

/// Joints are the nodes that move the meshes' bones and their ancestors (parents first). Each is
/// placed by the bind pose: a bone by its offset (inverse bind) matrix - with or without its
/// mesh's node transform, whichever agrees with the node tree and across meshes (FBX puts the
/// mesh node in the offset; glTF, COLLADA and DirectX X files do not); an ancestor that is no
/// bone from its child. Joints get three rotation DOFs (x, y, z), within +-180 degrees or the
/// range the animation needs; a single top joint becomes the translating root, otherwise a
/// translating "root" joint at the origin carries them. The animation is sampled at its key
/// times (at most key_rate per second) and each joint's turn fitted to its DOFs (fit_dofs), the
/// root's travel from its node's; translation of other joints cannot be kept (warned). Throws
/// Error for no triangles, non-finite or out-of-range (beyond 1e9 m) results, or more than
/// kMaxSceneJoints joints.
ModelRig rig_from_model(const ModelFile& model, const ModelRigOptions& options);

struct ModelAnimationInfo {
  std::string name;
  double seconds = 0;
  int channels = 0;
  int keys = 0;  ///< the most keys on one channel
};

/// The file's animations, in file order.
std::vector<ModelAnimationInfo> model_animations(const ModelFile& model);

/// The animation `which` names: an index ("0", "1", ...) or a name. Throws Error listing the
/// animations there are when none matches.
int find_model_animation(const ModelFile& model, const std::string& which);

}  // namespace leman::model
