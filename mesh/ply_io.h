// Stanford PLY reading (ascii, binary little and big endian) and atomic binary writing of
// triangle meshes with extra per-vertex properties (LEMAN stores its skin layers this way).
#pragma once
#include <map>
#include <string>
#include <vector>

#include "mesh/tri_mesh.h"

namespace leman::mesh {

struct PlyMesh {
  TriMesh mesh;
  /// Vertex properties other than x, y, z (and nx, ny, nz), one value per vertex, by name.
  std::map<std::string, VecX> properties;
  std::vector<std::string> comments;  ///< header comment lines, without "comment "
};

/// Parses PLY bytes. Polygons are fanned into triangles; elements other than vertex and face are
/// skipped. Throws Error naming `name` and the header line or element record that is wrong;
/// counts larger than the data can hold are refused before anything is allocated.
PlyMesh parse_ply(const std::string& bytes, const std::string& name);
PlyMesh read_ply(const std::string& path);

/// PLY bytes, binary little endian: x y z and every extra property as double, faces as uchar/int
/// lists, the comments in the header.
std::string ply_bytes(const PlyMesh& m);
/// Writes ply_bytes atomically. Throws Error.
void write_ply(const std::string& path, const PlyMesh& m);

/// Reads an OBJ or PLY mesh by its extension (case-insensitive). Throws Error for other ones.
TriMesh read_mesh(const std::string& path);

}  // namespace leman::mesh
