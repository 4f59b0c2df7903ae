// Small generated meshes for the mesh tests and benchmarks (header-only, no dependencies beyond
// tri_mesh.h).
#pragma once
#include <algorithm>
#include <map>
#include <vector>

#include "mesh/tri_mesh.h"

namespace leman::mesh::shapes {

/// An octahedron refined `levels` times by midpoint subdivision and pushed onto the sphere of
/// `radius` (8 x 4^levels triangles, outward).
inline TriMesh sphere(int levels, double radius = 1.0) {
  TriMesh m;
  m.vertices.resize(6, 3);
  m.vertices << 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1;
  m.triangles.resize(8, 3);
  m.triangles << 0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5;
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    std::vector<Vec3> verts;
    for (long i = 0; i < m.vertices.rows(); ++i) verts.push_back(m.vertices.row(i));
    auto midpoint = [&](int a, int b) {
      const auto key = std::make_pair(std::min(a, b), std::max(a, b));
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      verts.push_back(((verts[size_t(a)] + verts[size_t(b)]) / 2).normalized());
      return mid[key] = int(verts.size()) - 1;
    };
    Triangles f(m.triangles.rows() * 4, 3);
    for (long t = 0; t < m.triangles.rows(); ++t) {
      const int a = m.triangles(t, 0), b = m.triangles(t, 1), c = m.triangles(t, 2);
      const int ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      f.row(4 * t) << a, ab, ca;
      f.row(4 * t + 1) << ab, b, bc;
      f.row(4 * t + 2) << ca, bc, c;
      f.row(4 * t + 3) << ab, bc, ca;
    }
    m.triangles = f;
    m.vertices.resize(long(verts.size()), 3);
    for (size_t i = 0; i < verts.size(); ++i) m.vertices.row(long(i)) = verts[i].transpose();
  }
  m.vertices *= radius;
  return m;
}

/// The cube [0, size]^3: 8 vertices (vertex i at ((i & 1), (i >> 1 & 1), (i >> 2 & 1)) x size),
/// 12 outward triangles, two per face in the order z = 0, z = 1, y = 0, y = 1, x = 0, x = 1.
inline TriMesh cube(double size = 1.0) {
  TriMesh m;
  m.vertices.resize(8, 3);
  for (int i = 0; i < 8; ++i) m.vertices.row(i) << (i & 1), ((i >> 1) & 1), ((i >> 2) & 1);
  m.vertices *= size;
  m.triangles.resize(12, 3);
  m.triangles << 0, 2, 1, 1, 2, 3,  // z = 0
      4, 5, 6, 5, 7, 6,             // z = 1
      0, 1, 4, 1, 5, 4,             // y = 0
      2, 6, 3, 3, 6, 7,             // y = 1
      0, 4, 2, 2, 4, 6,             // x = 0
      1, 3, 5, 3, 7, 5;             // x = 1
  return m;
}

/// The mesh without the triangles for which `drop(t)` is true (vertices kept).
template <class Drop>
TriMesh without(const TriMesh& m, Drop drop) {
  TriMesh out;
  out.vertices = m.vertices;
  std::vector<long> keep;
  for (long t = 0; t < m.triangles.rows(); ++t)
    if (!drop(t)) keep.push_back(t);
  out.triangles.resize(long(keep.size()), 3);
  for (size_t i = 0; i < keep.size(); ++i) out.triangles.row(long(i)) = m.triangles.row(keep[i]);
  return out;
}

/// Both meshes in one (the second's indices shifted).
inline TriMesh merged(const TriMesh& a, const TriMesh& b) {
  TriMesh m;
  m.vertices.resize(a.vertices.rows() + b.vertices.rows(), 3);
  m.vertices << a.vertices, b.vertices;
  m.triangles.resize(a.triangles.rows() + b.triangles.rows(), 3);
  m.triangles << a.triangles, (b.triangles.array() + int(a.vertices.rows())).matrix();
  return m;
}

}  // namespace leman::mesh::shapes
