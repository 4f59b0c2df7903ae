// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// A model file as plain data: the node tree, the meshes with their bones and weights, the
// animations, exactly as the file gives them (file units, the file's transforms). This is what
// the sandboxed assimp reader hands back over a pipe (model_bytes / parse_model_bytes), and what
// import_model turns into a scene. Nothing here depends on assimp.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "core/types.h"

namespace leman::model {

struct ModelNode {
  std::string name;
  int parent = -1;               ///< index of an earlier node; -1 for the root (node 0 only)
  Mat4 local = Mat4::Identity();  ///< transform relative to the parent (file units)
  std::vector<int> meshes;       ///< meshes placed at this node
};

struct ModelBone {
  int node = -1;                  ///< node that moves the bone
  Mat4 offset = Mat4::Identity();  ///< mesh space -> bone space at the bind pose (inverse bind)
  std::vector<std::pair<int, float>> weights;  ///< (vertex of the mesh, weight)
};

struct ModelMesh {
  std::string name;
  Positions vertices;  ///< file units, the mesh's own space
  Triangles triangles;
  std::vector<ModelBone> bones;
};

template <class V>
struct TimedKey {
  double time = 0;  ///< ticks
  V value;
};

/// One node's animated local transform: keys of translation, rotation (quaternion w, x, y, z)
/// and scale, each sorted by time; a node without a channel keeps its local transform.
struct ModelChannel {
  int node = -1;
  std::vector<TimedKey<Vec3>> position;
  std::vector<TimedKey<Eigen::Vector4d>> rotation;  ///< (w, x, y, z)
  std::vector<TimedKey<Vec3>> scaling;
};

struct ModelAnimation {
  std::string name;
  double duration = 0;          ///< ticks
  double ticks_per_second = 0;  ///< 0 when the file does not say
  std::vector<ModelChannel> channels;
};

struct ModelFile {
  std::vector<ModelNode> nodes;  ///< parents first; node 0 is the root
  std::vector<ModelMesh> meshes;
  std::vector<ModelAnimation> animations;
  double unit_scale = 0;   ///< metres per file unit when the file says (FBX UnitScaleFactor), else 0
  std::string unit_source;  ///< where unit_scale came from, for the report
};

/// What a model may hold; checked while it is read back, before anything is allocated for it.
struct ModelBudget {
  long nodes = 200'000;
  long vertices = 10'000'000;     ///< over all meshes
  long triangles = 20'000'000;    ///< over all meshes
  long weights = 40'000'000;      ///< bone weights over all meshes
  long keys = 50'000'000;         ///< animation keys over all channels
  long name_bytes = 4096;         ///< longest name
};

/// The model as bytes (a private little-endian wire format of this program, with a version tag).
std::string model_bytes(const ModelFile& model);

/// Reads model_bytes back. Every count is checked against `budget` and against the bytes left
/// before it is used; every index (parent, mesh, node, vertex) against its range; every number
/// must be finite. Throws Error "<name>: <what is wrong>".
ModelFile parse_model_bytes(const std::string& bytes, const std::string& name,
                            const ModelBudget& budget = {});

}  // namespace leman::model
