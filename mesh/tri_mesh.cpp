#include "mesh/tri_mesh.h"

#include <algorithm>
#include <cstdint>
#include <map>
#include <numeric>
#include <set>

#include "core/error.h"

namespace leman::mesh {
namespace {

Vec3 corner(const Positions& v, const Triangles& f, long t, int k) { return v.row(f(t, k)); }

Vec3 face_cross(const Positions& v, const Triangles& f, long t) {
  const Vec3 a = corner(v, f, t, 0), b = corner(v, f, t, 1), c = corner(v, f, t, 2);
  return (b - a).cross(c - a);
}

int find_root(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

}  // namespace

VecX vertex_areas(const Positions& v, const Triangles& f) {
  VecX a = VecX::Zero(v.rows());
  for (long t = 0; t < f.rows(); ++t) {
    const double third = face_cross(v, f, t).norm() / 6.0;
    for (int k = 0; k < 3; ++k) a[f(t, k)] += third;
  }
  return a;
}

Positions vertex_normals(const Positions& v, const Triangles& f) {
  Positions n = Positions::Zero(v.rows(), 3);
  for (long t = 0; t < f.rows(); ++t) {
    const Vec3 c = face_cross(v, f, t);
    for (int k = 0; k < 3; ++k) n.row(f(t, k)) += c.transpose();
  }
  for (long i = 0; i < n.rows(); ++i) {
    const double len = n.row(i).norm();
    if (len > 0) n.row(i) /= len;
  }
  return n;
}

double surface_area(const Positions& v, const Triangles& f) {
  double a = 0;
  for (long t = 0; t < f.rows(); ++t) a += face_cross(v, f, t).norm() / 2.0;
  return a;
}

double enclosed_volume(const Positions& v, const Triangles& f) {
  double vol = 0;
  for (long t = 0; t < f.rows(); ++t)
    vol += corner(v, f, t, 0).dot(corner(v, f, t, 1).cross(corner(v, f, t, 2)));
  return vol / 6.0;
}

std::vector<std::pair<int, int>> unique_edges(const Triangles& f) {
  std::vector<std::pair<int, int>> e;
  e.reserve(size_t(f.rows()) * 3);
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k) {
      int a = f(t, k), b = f(t, (k + 1) % 3);
      e.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(e.begin(), e.end());
  e.erase(std::unique(e.begin(), e.end()), e.end());
  return e;
}

std::vector<std::pair<int, int>> opposite_vertex_pairs(const Triangles& f) {
  // (edge, opposite vertex) records, sorted so the two triangles of an edge are adjacent.
  std::vector<std::tuple<int, int, int>> rec;
  rec.reserve(size_t(f.rows()) * 3);
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k) {
      int a = f(t, k), b = f(t, (k + 1) % 3), c = f(t, (k + 2) % 3);
      rec.emplace_back(std::min(a, b), std::max(a, b), c);
    }
  std::sort(rec.begin(), rec.end());
  std::vector<std::pair<int, int>> out;
  for (size_t i = 0; i + 1 < rec.size(); ++i) {
    if (std::get<0>(rec[i]) == std::get<0>(rec[i + 1]) &&
        std::get<1>(rec[i]) == std::get<1>(rec[i + 1])) {
      int c = std::get<2>(rec[i]), d = std::get<2>(rec[i + 1]);
      if (c != d) out.emplace_back(std::min(c, d), std::max(c, d));
      ++i;
    }
  }
  return out;
}

std::optional<std::string> closed_manifold_problem(const Positions& v, const Triangles& f) {
  if (f.rows() == 0) return "the mesh has no triangles";
  std::map<std::pair<int, int>, int> directed;
  for (long t = 0; t < f.rows(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int a = f(t, k), b = f(t, (k + 1) % 3);
      if (a < 0 || a >= v.rows()) return "triangle " + std::to_string(t) + " has an invalid vertex index";
      if (a == b) return "triangle " + std::to_string(t) + " is degenerate (repeated vertex)";
      if (++directed[{a, b}] > 1)
        return "edge " + std::to_string(a) + "-" + std::to_string(b) +
               " is used twice in the same direction (non-manifold or inconsistent orientation)";
    }
  }
  for (const auto& [e, n] : directed)
    if (!directed.count({e.second, e.first}))
      return "edge " + std::to_string(e.first) + "-" + std::to_string(e.second) +
             " is on a boundary (the mesh has a hole)";
  // Non-manifold vertices: the triangles around each vertex must form a single fan.
  std::vector<std::vector<std::pair<int, int>>> ring(size_t(v.rows()));
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k) ring[f(t, k)].emplace_back(f(t, (k + 1) % 3), f(t, (k + 2) % 3));
  for (size_t i = 0; i < ring.size(); ++i) {
    if (ring[i].empty()) continue;
    std::map<int, int> next;
    for (auto [a, b] : ring[i]) next[a] = b;
    int start = ring[i][0].first, cur = start, steps = 0;
    do {
      cur = next[cur];
      ++steps;
    } while (cur != start && steps <= int(ring[i].size()));
    if (steps != int(ring[i].size()))
      return "vertex " + std::to_string(i) + " is non-manifold (its triangles form several fans)";
  }
  return std::nullopt;
}

namespace {

// Interleaves the low 21 bits of x, y and z.
uint64_t morton(uint32_t x, uint32_t y, uint32_t z) {
  auto spread = [](uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffULL;
    v = (v | v << 16) & 0x1f0000ff0000ffULL;
    v = (v | v << 8) & 0x100f00f00f00f00fULL;
    v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
    v = (v | v << 2) & 0x1249249249249249ULL;
    return v;
  };
  return spread(x) | spread(y) << 1 | spread(z) << 2;
}

}  // namespace

void reorder_spatially(TriMesh& m) {
  const long n = m.vertices.rows();
  if (n == 0) return;
  const Vec3 lo = m.vertices.colwise().minCoeff(), hi = m.vertices.colwise().maxCoeff();
  const double extent = std::max((hi - lo).maxCoeff(), 1e-300);
  std::vector<std::pair<uint64_t, int>> key(static_cast<size_t>(n));
  for (long i = 0; i < n; ++i) {
    const Vec3 q = (Vec3(m.vertices.row(i)) - lo) / extent * double((1 << 21) - 1);
    key[size_t(i)] = {morton(uint32_t(q.x()), uint32_t(q.y()), uint32_t(q.z())), int(i)};
  }
  std::sort(key.begin(), key.end());
  std::vector<int> new_index(static_cast<size_t>(n));
  Positions v(n, 3);
  for (long k = 0; k < n; ++k) {
    new_index[size_t(key[size_t(k)].second)] = int(k);
    v.row(k) = m.vertices.row(key[size_t(k)].second);
  }
  m.vertices = std::move(v);
  for (long t = 0; t < m.triangles.rows(); ++t)
    for (int c = 0; c < 3; ++c) m.triangles(t, c) = new_index[size_t(m.triangles(t, c))];
  // Triangles in the order of their smallest vertex, keeping each triangle's orientation.
  std::vector<std::pair<int, long>> tk(size_t(m.triangles.rows()));
  for (long t = 0; t < m.triangles.rows(); ++t) tk[size_t(t)] = {m.triangles.row(t).minCoeff(), t};
  std::sort(tk.begin(), tk.end());
  Triangles f(m.triangles.rows(), 3);
  for (size_t k = 0; k < tk.size(); ++k) f.row(long(k)) = m.triangles.row(tk[k].second);
  m.triangles = std::move(f);
}

int triangle_components(const Triangles& f, int vertex_count, std::vector<int>& label) {
  std::vector<int> parent(static_cast<size_t>(vertex_count));
  std::iota(parent.begin(), parent.end(), 0);
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 1; k < 3; ++k) {
      int a = find_root(parent, f(t, 0)), b = find_root(parent, f(t, k));
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  std::map<int, int> ids;
  label.resize(size_t(f.rows()));
  for (long t = 0; t < f.rows(); ++t) {
    const int r = find_root(parent, f(t, 0));
    auto it = ids.emplace(r, int(ids.size())).first;
    label[size_t(t)] = it->second;
  }
  return int(ids.size());
}

CleanReport clean(TriMesh& m) {
  CleanReport rep;
  const Positions& v = m.vertices;
  // 1. Degenerate (repeated index or zero area) and duplicate triangles.
  std::vector<Eigen::RowVector3i> kept;
  std::set<std::array<int, 3>> seen;
  const double area_eps = 1e-14;
  for (long t = 0; t < m.triangles.rows(); ++t) {
    const auto tri = m.triangles.row(t);
    std::array<int, 3> key = {tri(0), tri(1), tri(2)};
    std::sort(key.begin(), key.end());
    const bool repeated = key[0] == key[1] || key[1] == key[2];
    if (repeated || face_cross(v, m.triangles, t).norm() < area_eps || !seen.insert(key).second) {
      ++rep.degenerate_removed;
      continue;
    }
    kept.push_back(tri);
  }
  check(!kept.empty(), "mesh cleaning: no valid triangles left");
  Triangles f(long(kept.size()), 3);
  for (size_t i = 0; i < kept.size(); ++i) f.row(long(i)) = kept[i];
  // 2. Keep the largest component (by triangle count).
  std::vector<int> label;
  const int ncomp = triangle_components(f, int(v.rows()), label);
  if (ncomp > 1) {
    std::vector<int> count(size_t(ncomp), 0);
    for (int l : label) ++count[size_t(l)];
    const int best = int(std::max_element(count.begin(), count.end()) - count.begin());
    Triangles g(count[size_t(best)], 3);
    long j = 0;
    for (long t = 0; t < f.rows(); ++t)
      if (label[size_t(t)] == best) g.row(j++) = f.row(t);
    f = g;
    rep.components_dropped = ncomp - 1;
  }
  // 3. Drop unreferenced vertices.
  std::vector<int> remap(size_t(v.rows()), -1);
  int nv = 0;
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k)
      if (remap[size_t(f(t, k))] < 0) remap[size_t(f(t, k))] = nv++;
  Positions nvtx(nv, 3);
  for (long i = 0; i < v.rows(); ++i)
    if (remap[size_t(i)] >= 0) nvtx.row(remap[size_t(i)]) = v.row(i);
  rep.unreferenced_removed = int(v.rows()) - nv;
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k) f(t, k) = remap[size_t(f(t, k))];
  // 4. Outward orientation.
  if (enclosed_volume(nvtx, f) < 0) f.col(1).swap(f.col(2));
  m.vertices = std::move(nvtx);
  m.triangles = std::move(f);
  return rep;
}

}  // namespace leman::mesh
