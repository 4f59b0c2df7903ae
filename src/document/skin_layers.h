// The skin with its layers as a file: a binary PLY whose vertices carry fat, tissue, anchor and pin
// properties, with the joints they refer to named in the header (see docs/scene-format.md).
#pragma once
#include <string>

#include "mesh/ply_io.h"
#include "document/scene.h"

namespace leman::model {

/// The PLY form of a skin with layers; joints are named in "leman-joint <index> <name>" comments.
mesh::PlyMesh skin_layers_ply(const SkinRest& layers, const Skeleton& skeleton);

/// Reads layers back, mapping joint names onto `skeleton`. Throws Error naming `name` and the
/// property or joint that is wrong (missing, non-finite, out of range, not a closed manifold).
SkinRest skin_layers_from_ply(const mesh::PlyMesh& ply, const Skeleton& skeleton, const std::string& name);

void write_skin_layers(const std::string& path, const SkinRest& layers, const Skeleton& skeleton);
SkinRest read_skin_layers(const std::string& path, const Skeleton& skeleton);

/// Checks a SkinRest for consistent sizes and joint indices within the skeleton. Throws Error.
void check_skin_layers(const SkinRest& layers, const Skeleton& skeleton, const std::string& name);

}  // namespace leman::model
