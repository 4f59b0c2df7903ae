// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// The one place assimp is called: a model file read into plain data. Run it in a sandbox
// (formats/sandbox.h): assimp trusts its input.
#pragma once
#include <string>

#include "formats/model_file.h"

namespace leman::model {

/// Reads `path` with assimp (triangulated, identical vertices joined, points and lines dropped).
/// The node tree is walked without recursion. FBX's UnitScaleFactor (centimetres per unit)
/// becomes unit_scale in metres. Throws Error with assimp's message when it cannot read the file.
ModelFile read_model_with_assimp(const std::string& path);

}  // namespace leman::model
