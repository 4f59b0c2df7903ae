// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// Characters from other tools (FBX, COLLADA, glTF, OBJ, ... through assimp, which stays behind
// this header): the node hierarchy above the mesh's bones becomes the skeleton, the meshes the skin.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "mesh/tri_mesh.h"
#include "document/scene.h"

namespace leman::model {

struct ModelImport {
  double scale = 1.0;  ///< metres per file unit
};

struct ImportedModel {
  Scene scene;                            ///< skeleton, no muscles yet, default settings
  mesh::TriMesh skin;                     ///< every mesh in the bind pose, welded, world units
  std::optional<std::string> skin_problem;  ///< why the skin is not a closed manifold, if it is not
  std::vector<std::string> warnings;
};

/// Reads a model file. Joints are the nodes that deform the mesh (its bones) and their ancestors,
/// parents first, each with its bind-pose offset and rest rotation and three rotation DOFs
/// (x, y, z within [-180, 180] degrees); a file without bones gets a single root joint. Throws
/// Error naming the file when it cannot be read or holds no triangles.
ImportedModel import_model(const std::string& path, const ModelImport& options);

}  // namespace leman::model
