#include "mesh/obj_io.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <vector>

#include "core/error.h"
#include "core/files.h"
#include "core/memory.h"

namespace leman::mesh {
namespace {

void append_number(std::string& out, double x) {
  char buf[32];
  const int n = std::snprintf(buf, sizeof buf, "%.9g", x);
  out.append(buf, size_t(n));
}

}  // namespace

std::string obj_text(const TriMesh& m, const Positions* normals) {
  std::string out;
  out.reserve(size_t(m.vertices.rows()) * 40 + size_t(m.triangles.rows()) * 24);
  out += "# LEMAN skin\n";
  for (long i = 0; i < m.vertices.rows(); ++i) {
    out += "v";
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      append_number(out, m.vertices(i, k));
    }
    out += '\n';
  }
  const bool with_n = normals && normals->rows() == m.vertices.rows();
  if (with_n)
    for (long i = 0; i < normals->rows(); ++i) {
      out += "vn";
      for (int k = 0; k < 3; ++k) {
        out += ' ';
        append_number(out, (*normals)(i, k));
      }
      out += '\n';
    }
  for (long t = 0; t < m.triangles.rows(); ++t) {
    out += "f";
    for (int k = 0; k < 3; ++k) {
      const std::string idx = std::to_string(m.triangles(t, k) + 1);
      out += ' ';
      out += idx;
      if (with_n) out += "//" + idx;
    }
    out += '\n';
  }
  return out;
}

void write_obj(const std::string& path, const TriMesh& m, const Positions* normals) {
  write_file_atomic(path, obj_text(m, normals));
}

TriMesh parse_obj(const std::string& text, const std::string& name) {
  std::vector<Vec3> verts;
  std::vector<Eigen::RowVector3i> tris;
  std::string line;
  int lineno = 0;
  auto fail = [&](const std::string& what) {
    throw Error(name + ":" + std::to_string(lineno) + ": " + what);
  };
  // What the arrays hold (and the copies made from them at the end), checked as they grow.
  auto budget = [&] {
    check_memory(double(verts.capacity()) * 2 * sizeof(Vec3) + double(tris.capacity()) * 2 * 12,
                 name + ": " + std::to_string(verts.size()) + " vertices and " + std::to_string(tris.size()) +
                     " triangles so far",
                 "use a smaller mesh");
  };
  size_t next_check = size_t(1) << 20;
  for (size_t start = 0; start < text.size();) {
    const size_t end = std::min(text.find('\n', start), text.size());
    line.assign(text, start, end - start);
    start = end + 1;
    ++lineno;
    if (verts.size() + tris.size() > next_check) {
      budget();
      next_check *= 2;
    }
    std::istringstream ls(line);
    std::string tag;
    if (!(ls >> tag) || tag[0] == '#') continue;
    if (tag == "v") {
      Vec3 p;
      for (int k = 0; k < 3; ++k) {
        std::string tok;
        if (!(ls >> tok)) fail("vertex needs 3 coordinates");
        double x = 0;
        auto [ptr, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), x);
        if (ec != std::errc() || ptr != tok.data() + tok.size() || !std::isfinite(x))
          fail("bad vertex coordinate '" + excerpt(tok) + "'");
        if (std::abs(x) > kMaxCoordinate)
          fail("vertex coordinate " + excerpt(tok) + " is more than 1e9 m from the origin");
        p[k] = x;
      }
      verts.push_back(p);
      if (verts.size() > kMaxMeshVertices) fail("more than " + std::to_string(kMaxMeshVertices) + " vertices");
    } else if (tag == "f") {
      std::vector<int> idx;
      std::string tok;
      while (ls >> tok) {
        const std::string head = tok.substr(0, tok.find('/'));
        long i = 0;
        auto [ptr, ec] = std::from_chars(head.data(), head.data() + head.size(), i);
        if (ec != std::errc() || ptr != head.data() + head.size() || i == 0)
          fail("bad face index '" + excerpt(tok) + "'");
        const long resolved = i > 0 ? i - 1 : long(verts.size()) + i;
        if (resolved < 0 || resolved >= long(verts.size()))
          fail("face index " + std::to_string(i) + " refers to a vertex not yet defined");
        idx.push_back(int(resolved));
      }
      if (idx.size() < 3) fail("face needs at least 3 vertices");
      if (tris.size() + idx.size() > kMaxMeshTriangles) fail("more than " + std::to_string(kMaxMeshTriangles) + " triangles");
      for (size_t k = 1; k + 1 < idx.size(); ++k) tris.emplace_back(idx[0], idx[k], idx[k + 1]);
    }
  }
  check(!verts.empty() && !tris.empty(), name + ": no vertices or faces found");
  TriMesh m;
  m.vertices.resize(long(verts.size()), 3);
  for (size_t i = 0; i < verts.size(); ++i) m.vertices.row(long(i)) = verts[i].transpose();
  m.triangles.resize(long(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) m.triangles.row(long(i)) = tris[i];
  return m;
}

TriMesh read_obj(const std::string& path) { return parse_obj(read_file(path), path); }

}  // namespace leman::mesh
