// Wavefront OBJ reading and (atomic) writing of triangle meshes.
#pragma once
#include <string>

#include "mesh/tri_mesh.h"

namespace leman::mesh {

/// OBJ text for a mesh; with normals when `normals` has one row per vertex.
std::string obj_text(const TriMesh& m, const Positions* normals = nullptr);

/// Writes an OBJ atomically (never a half-written file under `path`). Throws Error.
void write_obj(const std::string& path, const TriMesh& m, const Positions* normals = nullptr);

/// Parses OBJ text (v and f records; polygons are fanned into triangles; other records ignored).
/// Throws Error naming `name`, the line and what is wrong.
TriMesh parse_obj(const std::string& text, const std::string& name);

/// Reads an OBJ file. Throws Error.
TriMesh read_obj(const std::string& path);

}  // namespace leman::mesh
