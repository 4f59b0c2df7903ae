// The skin's self-collision: the hierarchy's build and refit, its traversal, the pair lists and
// the two responses (proximity pushes, continuous cuts). Longer than most files because all of
// them share the hierarchy's private layout; splitting them would expose it.
#include "sim/self_collision.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <cmath>
#include <cstdlib>
#include <map>
#include <numeric>

#include "core/error.h"

namespace leman::model {
namespace {

constexpr int kLeaf = 4;  // triangles per leaf

using Clock = std::chrono::steady_clock;

// cos(theta + alpha) from cos(theta) and cos(alpha), both angles within [0, pi].
inline double cos_sum(double ct, double ca) {
  const double st = std::sqrt(std::max(0.0, 1 - ct * ct)), sa = std::sqrt(std::max(0.0, 1 - ca * ca));
  return ct * ca - st * sa;
}

// The cone holding cones (a, ca) and (b, cb): its axis and cosine, -1 once wider than a
// hemisphere (a patch that wide can fold onto itself: never skipped).
inline void merge_cones(const float* a, float ca, const float* b, float cb, float* axis, float& c) {
  c = -1;
  const double sx = double(a[0]) + b[0], sy = double(a[1]) + b[1], sz = double(a[2]) + b[2];
  const double len = std::sqrt(sx * sx + sy * sy + sz * sz);
  axis[0] = axis[1] = axis[2] = 0;
  if (ca < 0 || cb < 0 || len < 1e-12) return;
  axis[0] = float(sx / len);
  axis[1] = float(sy / len);
  axis[2] = float(sz / len);
  const double da = (a[0] * sx + a[1] * sy + a[2] * sz) / len, db = (b[0] * sx + b[1] * sy + b[2] * sz) / len;
  const double m = std::min(cos_sum(std::clamp(da, -1.0, 1.0), ca), cos_sum(std::clamp(db, -1.0, 1.0), cb));
  c = m < 0 ? -1.0f : float(m);
}

inline bool boxes_overlap(const float* a, const float* b) {
  return a[0] <= b[3] && b[0] <= a[3] && a[1] <= b[4] && b[1] <= a[4] && a[2] <= b[5] && b[2] <= a[5];
}

// Whether the pair's two primitives (a point and a triangle: vertices 0 and 1-3; two edges: 0-1
// and 2-3), each over the positions `a` and `b` of its vertices (the same array for one
// configuration, the start and the end for a straight motion), keep more than `gap` apart along
// some axis. Then no point of one comes within `gap` of the other at any time of the motion
// (each primitive stays inside the box of its ends' positions), so the exact test can be skipped.
inline bool apart_by_box(PairKind kind, const Vec3 a[4], const Vec3 b[4], double gap) {
  const int split = kind == PairKind::point_triangle ? 1 : 2;
  for (int k = 0; k < 3; ++k) {
    double lo0 = 1e300, hi0 = -1e300, lo1 = 1e300, hi1 = -1e300;
    for (int i = 0; i < 4; ++i) {
      const double p = a[i][k], q = b[i][k];
      double& lo = i < split ? lo0 : lo1;
      double& hi = i < split ? hi0 : hi1;
      lo = std::min({lo, p, q});
      hi = std::max({hi, p, q});
    }
    // A margin over the gap, so that rounding in the exact distance cannot disagree.
    const double margin = gap * (1 + 1e-9) + 1e-12;
    if (lo1 - hi0 > margin || lo0 - hi1 > margin) return true;
  }
  return false;
}

inline Vec3 unit_normal(const Positions& x, int a, int b, int c) {
  const Vec3 n = (Vec3(x.row(b)) - Vec3(x.row(a))).cross(Vec3(x.row(c)) - Vec3(x.row(a)));
  const double len = n.norm();
  return len > 1e-300 ? Vec3(n / len) : Vec3::Zero();
}

}  // namespace

SelfCollision::SelfCollision(const Triangles& triangles, const Positions& rest, const std::vector<char>& fixed)
    : tri_(triangles), n_vertices_(rest.rows()), fixed_(fixed) {
  const long nt = tri_.rows();
  check(long(fixed_.size()) == n_vertices_, "self-collision: one fixed flag per vertex");
  check(nt > 0 && (tri_.array() >= 0).all() && (tri_.array() < n_vertices_).all(),
        "self-collision: triangle indices out of range");
  // Ownership: each vertex and each edge is listed under the first triangle that has it, so
  // every vertex-triangle and edge-edge pair is found from exactly one pair of triangles.
  std::vector<int> vertex_owner(size_t(n_vertices_), -1);
  std::map<std::pair<int, int>, int> edge_id;
  std::vector<std::vector<int>> ov{size_t(nt)}, oe{size_t(nt)};
  for (long t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      const int v = tri_(t, k), w = tri_(t, (k + 1) % 3);
      if (vertex_owner[size_t(v)] < 0) {
        vertex_owner[size_t(v)] = int(t);
        ov[size_t(t)].push_back(v);
      }
      const auto key = std::minmax(v, w);
      const auto [it, fresh] = edge_id.emplace(std::pair<int, int>(key.first, key.second), int(edges_.size()));
      if (fresh) {
        oe[size_t(t)].push_back(int(edges_.size()));
        edges_.emplace_back(key.first, key.second);
      }
      tri_edges_.push_back(it->second);
    }
  owned_vertex_start_.assign(size_t(nt) + 1, 0);
  owned_edge_start_.assign(size_t(nt) + 1, 0);
  for (long t = 0; t < nt; ++t) {
    owned_vertex_start_[size_t(t) + 1] = owned_vertex_start_[size_t(t)] + int(ov[size_t(t)].size());
    owned_edge_start_[size_t(t) + 1] = owned_edge_start_[size_t(t)] + int(oe[size_t(t)].size());
    owned_vertex_.insert(owned_vertex_.end(), ov[size_t(t)].begin(), ov[size_t(t)].end());
    owned_edge_.insert(owned_edge_.end(), oe[size_t(t)].begin(), oe[size_t(t)].end());
  }
  build_tree(rest);
  describe_nodes();
  tri_box_.resize(size_t(nt) * 6);
  normal_.resize(size_t(nt) * 9);
}

// The hierarchy bottom-up: clusters of triangles joined across edges, merged pairwise level by
// level (each cluster with the unmatched neighbour whose rest centroid is nearest, the smaller
// pair first), first into leaves of up to kLeaf triangles, then into the tree. Every node is
// then one patch joined across edges, which the normal-cone test needs. Separate parts of the
// skin are joined last under nodes that are not patches. Nodes end in preorder.
void SelfCollision::build_tree(const Positions& rest) {
  const long nt = tri_.rows();
  // Triangles across each edge.
  std::vector<std::vector<int>> edge_tris(edges_.size());
  for (long t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) edge_tris[size_t(tri_edges_[size_t(3 * t + k)])].push_back(int(t));
  struct Cluster {
    Vec3 sum = Vec3::Zero();  // of triangle centroids
    int count = 0;
    int node = -1;            // tree node, once a leaf or above
    std::vector<int> tris;    // while below a leaf
  };
  struct Built {
    int left = -1, right = -1;
    std::vector<int> tris;
    bool patch = true;
  };
  std::vector<Built> built;
  std::vector<Cluster> cl(static_cast<size_t>(nt));
  std::vector<int> of(static_cast<size_t>(nt));  // each triangle's cluster
  for (long t = 0; t < nt; ++t) {
    cl[size_t(t)].sum = ((rest.row(tri_(t, 0)) + rest.row(tri_(t, 1)) + rest.row(tri_(t, 2))) / 3.0).transpose();
    cl[size_t(t)].count = 1;
    cl[size_t(t)].tris = {int(t)};
    of[size_t(t)] = int(t);
  }
  // One level of greedy matching; `leaves`: merge only into clusters of up to kLeaf triangles.
  auto level = [&](bool leaves) {
    const size_t n = cl.size();
    std::vector<std::vector<int>> nb(n);
    for (const auto& ts : edge_tris)
      for (size_t i = 0; i < ts.size(); ++i)
        for (size_t j = i + 1; j < ts.size(); ++j) {
          const int a = of[size_t(ts[i])], b = of[size_t(ts[j])];
          if (a != b) {
            nb[size_t(a)].push_back(b);
            nb[size_t(b)].push_back(a);
          }
        }
    std::vector<int> mate(n, -1);
    bool merged = false;
    for (size_t a = 0; a < n; ++a) {
      if (mate[a] >= 0) continue;
      std::sort(nb[a].begin(), nb[a].end());
      nb[a].erase(std::unique(nb[a].begin(), nb[a].end()), nb[a].end());
      int best = -1;
      double best_d = 0;
      int best_c = 0;
      const Vec3 ca = cl[a].sum / cl[a].count;
      for (int b : nb[a]) {
        if (mate[size_t(b)] >= 0) continue;
        const int c = cl[a].count + cl[size_t(b)].count;
        if (leaves && c > kLeaf) continue;
        const double d = (ca - cl[size_t(b)].sum / cl[size_t(b)].count).squaredNorm();
        if (best < 0 || c < best_c || (c == best_c && d < best_d)) {
          best = b;
          best_d = d;
          best_c = c;
        }
      }
      if (best < 0) continue;
      mate[a] = best;
      mate[size_t(best)] = int(a);
      merged = true;
    }
    if (!merged) return false;
    std::vector<Cluster> next;
    std::vector<int> index(n, -1);
    for (size_t a = 0; a < n; ++a) {
      if (index[a] >= 0) continue;
      Cluster c = std::move(cl[a]);
      index[a] = int(next.size());
      if (mate[a] >= 0) {
        Cluster& d = cl[size_t(mate[a])];
        index[size_t(mate[a])] = int(next.size());
        c.sum += d.sum;
        c.count += d.count;
        if (leaves) {
          c.tris.insert(c.tris.end(), d.tris.begin(), d.tris.end());
        } else {
          built.push_back({c.node, d.node, {}, true});
          c.node = int(built.size()) - 1;
        }
      }
      next.push_back(std::move(c));
    }
    for (auto& o : of) o = index[size_t(o)];
    cl = std::move(next);
    return true;
  };
  while (level(true)) {
  }
  for (Cluster& c : cl) {  // the leaves
    built.push_back({-1, -1, std::move(c.tris), true});
    c.node = int(built.size()) - 1;
  }
  while (cl.size() > 1 && level(false)) {
  }
  // Separate parts: joined in order, as nodes that are not one patch.
  while (cl.size() > 1) {
    std::vector<Cluster> next;
    for (size_t a = 0; a + 1 < cl.size(); a += 2) {
      built.push_back({cl[a].node, cl[a + 1].node, {}, false});
      Cluster c;
      c.node = int(built.size()) - 1;
      c.count = cl[a].count + cl[a + 1].count;
      next.push_back(std::move(c));
    }
    if (cl.size() % 2) next.push_back(std::move(cl.back()));
    cl = std::move(next);
  }
  // Preorder, with each node's triangles contiguous in order_.
  nodes_.clear();
  order_.clear();
  std::function<int(int)> emit = [&](int b) -> int {
    const int id = int(nodes_.size());
    nodes_.emplace_back();
    nodes_[size_t(id)].first = int(order_.size());
    if (built[size_t(b)].left < 0) {
      for (int t : built[size_t(b)].tris) order_.push_back(t);
    } else {
      const int l = emit(built[size_t(b)].left);
      const int r = emit(built[size_t(b)].right);
      nodes_[size_t(id)].left = l;
      nodes_[size_t(id)].right = r;
    }
    nodes_[size_t(id)].count = int(order_.size()) - nodes_[size_t(id)].first;
    nodes_[size_t(id)].connected = built[size_t(b)].patch;
    return id;
  };
  emit(cl[0].node);
}

// Every node's boundary (its edges that a triangle outside it also has, with how many of the
// node's triangles have each) and whether its triangles form one patch joined across edges,
// children first: a node's boundary is among its children's, and it is one patch when both
// children are and they share an edge. (Triangles joined at a vertex only can lie over each
// other with their normals alike: only edge-joined patches are skipped by their normal cone.)
void SelfCollision::describe_nodes() {
  std::vector<int> degree(edges_.size(), 0);
  for (int e : tri_edges_) ++degree[size_t(e)];
  std::vector<std::vector<std::pair<int, int>>> counts(nodes_.size());
  auto keep_boundary = [&](std::vector<std::pair<int, int>>& c) {
    size_t w = 0;
    for (size_t i = 0; i < c.size();) {
      size_t j = i;
      int k = 0;
      while (j < c.size() && c[j].first == c[i].first) k += c[j++].second;
      if (k < degree[size_t(c[i].first)]) c[w++] = {c[i].first, k};
      i = j;
    }
    c.resize(w);
  };
  std::vector<std::vector<int>> lists(nodes_.size());
  for (int id = int(nodes_.size()) - 1; id >= 0; --id) {
    Node& n = nodes_[size_t(id)];
    std::vector<std::pair<int, int>>& c = counts[size_t(id)];
    if (n.left < 0) {
      for (int i = n.first; i < n.first + n.count; ++i)
        for (int k = 0; k < 3; ++k) c.emplace_back(tri_edges_[size_t(3 * order_[size_t(i)] + k)], 1);
      std::sort(c.begin(), c.end());
      n.connected = leaf_connected(n);
    } else {
      const auto &l = counts[size_t(n.left)], &r = counts[size_t(n.right)];
      std::merge(l.begin(), l.end(), r.begin(), r.end(), std::back_inserter(c));
      n.connected = nodes_[size_t(n.left)].connected && nodes_[size_t(n.right)].connected &&
                    shares(lists[size_t(n.left)], lists[size_t(n.right)]);
      counts[size_t(n.left)] = {};
      counts[size_t(n.right)] = {};
    }
    keep_boundary(c);
    for (const auto& [e, k] : c) lists[size_t(id)].push_back(e);
  }
  for (size_t id = 0; id < nodes_.size(); ++id) {
    nodes_[id].boundary = int(boundary_.size());
    nodes_[id].boundary_count = int(lists[id].size());
    boundary_.insert(boundary_.end(), lists[id].begin(), lists[id].end());
  }
}

bool SelfCollision::leaf_connected(const Node& n) const {
  // A leaf's few triangles, joined across shared edges.
  std::vector<int> group(size_t(n.count));
  std::iota(group.begin(), group.end(), 0);
  for (bool merged = true; merged;) {
    merged = false;
    for (int a = 0; a < n.count; ++a)
      for (int b = a + 1; b < n.count; ++b) {
        if (group[size_t(a)] == group[size_t(b)]) continue;
        bool share = false;
        for (int p = 0; p < 3; ++p)
          for (int q = 0; q < 3; ++q)
            share |= tri_edges_[size_t(3 * order_[size_t(n.first + a)] + p)] ==
                     tri_edges_[size_t(3 * order_[size_t(n.first + b)] + q)];
        if (!share) continue;
        const int ga = group[size_t(a)], gb = group[size_t(b)], g = std::min(ga, gb);
        for (int& x : group)
          if (x == ga || x == gb) x = g;
        merged = true;
      }
  }
  return std::all_of(group.begin(), group.end(), [](int g) { return g == 0; });
}

bool SelfCollision::shares(const std::vector<int>& a, const std::vector<int>& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (a[i] == b[j]) return true;
    if (a[i] < b[j])
      ++i;
    else
      ++j;
  }
  return false;
}

bool SelfCollision::adjacent(int a, int b) const {
  const Node &na = nodes_[size_t(a)], &nb = nodes_[size_t(b)];
  const int *p = boundary_.data() + na.boundary, *pe = p + na.boundary_count;
  const int *q = boundary_.data() + nb.boundary, *qe = q + nb.boundary_count;
  while (p < pe && q < qe) {
    if (*p == *q) return true;
    if (*p < *q)
      ++p;
    else
      ++q;
  }
  return false;
}

void SelfCollision::refit(const Positions& x0, const Positions& x, double pad, double cone_cos) {
  const long nt = tri_.rows();
  cone_cos_ = float(cone_cos);
  tbb::parallel_for(tbb::blocked_range<long>(0, nt, 1024), [&](const tbb::blocked_range<long>& br) {
    for (long t = br.begin(); t < br.end(); ++t) {
      const int a = tri_(t, 0), b = tri_(t, 1), c = tri_(t, 2);
      // The normal over the straight motion is a quadratic in t: in Bernstein form
      // (1 - t)^2 N0 + 2 t (1 - t) M / 2 + t^2 N1, a convex combination of N0, M and N1, so a
      // cone holding those three directions holds the normal at every time of the step.
      const Vec3 a0 = x0.row(a), b0 = x0.row(b), c0 = x0.row(c), a1 = x.row(a), b1 = x.row(b), c1 = x.row(c);
      const Vec3 n[3] = {(b0 - a0).cross(c0 - a0), (b0 - a0).cross(c1 - a1) + (b1 - a1).cross(c0 - a0),
                         (b1 - a1).cross(c1 - a1)};
      for (int j = 0; j < 3; ++j) {
        const double len = n[j].norm();
        // A degenerate end leaves no direction (the cone is then wide); a vanishing middle term
        // adds none.
        const Vec3 u = len > 1e-300 ? Vec3(n[j] / len) : Vec3::Zero();
        for (int k = 0; k < 3; ++k) normal_[size_t(9 * t + 3 * j + k)] = float(u[k]);
      }
      float* box = &tri_box_[size_t(6 * t)];
      for (int k = 0; k < 3; ++k) {
        const double lo = std::min({x0(a, k), x0(b, k), x0(c, k), x(a, k), x(b, k), x(c, k)});
        const double hi = std::max({x0(a, k), x0(b, k), x0(c, k), x(a, k), x(b, k), x(c, k)});
        box[k] = float(lo - pad);
        box[3 + k] = float(hi + pad);
      }
    }
  });
  // Leaves in parallel (most of the nodes), then the inner nodes children first.
  tbb::parallel_for(tbb::blocked_range<size_t>(0, nodes_.size(), 512), [&](const tbb::blocked_range<size_t>& br) {
    for (size_t i = br.begin(); i < br.end(); ++i) {
      Node& n = nodes_[i];
      if (n.left >= 0) continue;
      double s[3] = {0, 0, 0};
      bool degenerate = false;
      for (int k = 0; k < 3; ++k) {
        n.lo[k] = 1e30f;
        n.hi[k] = -1e30f;
      }
      for (int j = n.first; j < n.first + n.count; ++j) {
        const int t = order_[size_t(j)];
        const float* box = &tri_box_[size_t(6 * t)];
        for (int k = 0; k < 3; ++k) {
          n.lo[k] = std::min(n.lo[k], box[k]);
          n.hi[k] = std::max(n.hi[k], box[3 + k]);
        }
        const float* m = &normal_[size_t(9 * t)];
        degenerate |= (m[0] == 0 && m[1] == 0 && m[2] == 0) || (m[6] == 0 && m[7] == 0 && m[8] == 0);
        for (int k = 0; k < 3; ++k) s[k] += double(m[k]) + m[6 + k];
      }
      const double len = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
      n.cos_half = -1;
      if (!degenerate && len > 1e-12) {
        double c = 1;
        for (int k = 0; k < 3; ++k) n.axis[k] = float(s[k] / len);
        for (int j = n.first; j < n.first + n.count; ++j) {
          const int t = order_[size_t(j)];
          for (int j = 0; j < 3; ++j) {
            const float* m = &normal_[size_t(9 * t + 3 * j)];
            if (j == 1 && m[0] == 0 && m[1] == 0 && m[2] == 0) continue;
            c = std::min(c, (double(m[0]) * n.axis[0] + double(m[1]) * n.axis[1]) + double(m[2]) * n.axis[2]);
          }
        }
        n.cos_half = c < 0 ? -1.0f : float(c);
      }
      n.flat = n.connected && n.cos_half >= cone_cos;
    }
  });
  for (int i = int(nodes_.size()) - 1; i >= 0; --i) {
    Node& n = nodes_[size_t(i)];
    if (n.left < 0) continue;
    const Node &l = nodes_[size_t(n.left)], &r = nodes_[size_t(n.right)];
    for (int k = 0; k < 3; ++k) {
      n.lo[k] = std::min(l.lo[k], r.lo[k]);
      n.hi[k] = std::max(l.hi[k], r.hi[k]);
    }
    merge_cones(l.axis, l.cos_half, r.axis, r.cos_half, n.axis, n.cos_half);
    n.flat = n.connected && n.cos_half >= cone_cos;
  }
}

bool SelfCollision::union_flat(int a, int b) const {
  const Node &na = nodes_[size_t(a)], &nb = nodes_[size_t(b)];
  if (!na.flat || !nb.flat) return false;
  float axis[3], c;
  merge_cones(na.axis, na.cos_half, nb.axis, nb.cos_half, axis, c);
  return c >= cone_cos_;
}

void SelfCollision::leaf_pairs(int a, int b, std::vector<std::pair<int, int>>& out) const {
  const Node &na = nodes_[size_t(a)], &nb = nodes_[size_t(b)];
  for (int i = na.first; i < na.first + na.count; ++i) {
    const int ti = order_[size_t(i)];
    for (int j = a == b ? i + 1 : nb.first; j < nb.first + nb.count; ++j) {
      const int tj = order_[size_t(j)];
      if (boxes_overlap(&tri_box_[size_t(6 * ti)], &tri_box_[size_t(6 * tj)])) out.emplace_back(std::min(ti, tj), std::max(ti, tj));
    }
  }
}

void SelfCollision::self_test(int id, std::vector<std::pair<int, int>>& out, std::vector<Job>* plan, int split) const {
  const Node& n = nodes_[size_t(id)];
  if (n.flat) return;  // a connected patch whose normals keep within the cone cannot fold onto itself
  if (plan && split == 0) {
    plan->push_back({id, -1});
    return;
  }
  if (n.left < 0) {
    leaf_pairs(id, id, out);
    return;
  }
  self_test(n.left, out, plan, split - 1);
  self_test(n.right, out, plan, split - 1);
  pair_test(n.left, n.right, out, plan, split - 1);
}

void SelfCollision::pair_test(int a, int b, std::vector<std::pair<int, int>>& out, std::vector<Job>* plan,
                              int split) const {
  const Node &na = nodes_[size_t(a)], &nb = nodes_[size_t(b)];
  if (!(na.lo[0] <= nb.hi[0] && nb.lo[0] <= na.hi[0] && na.lo[1] <= nb.hi[1] && nb.lo[1] <= na.hi[1] &&
        na.lo[2] <= nb.hi[2] && nb.lo[2] <= na.hi[2]))
    return;
  // Two patches that meet and together keep within the cone are one patch that cannot fold.
  if (union_flat(a, b) && adjacent(a, b)) return;
  if (plan && split == 0) {
    plan->push_back({a, b});
    return;
  }
  if (na.left < 0 && nb.left < 0) {
    leaf_pairs(a, b, out);
  } else if (na.left < 0 || (nb.left >= 0 && nb.count > na.count)) {
    pair_test(a, nb.left, out, plan, split - 1);
    pair_test(a, nb.right, out, plan, split - 1);
  } else {
    pair_test(na.left, b, out, plan, split - 1);
    pair_test(na.right, b, out, plan, split - 1);
  }
}

// The vertex-triangle and edge-edge pairs of the candidate triangle pairs, each once: a vertex
// or an edge is taken from the triangle that owns it. Pairs that share a vertex are left out
// (neighbours always touch); a pair whose swept boxes do not meet cannot come close.
void SelfCollision::collect_pairs(const std::vector<std::pair<int, int>>& tri_pairs, const Positions& x0,
                                  const Positions& x, double pad) {
  auto box_of = [&](std::initializer_list<int> vs, float* b) {
    for (int k = 0; k < 3; ++k) {
      double lo = 1e300, hi = -1e300;
      for (int v : vs) {
        lo = std::min({lo, x0(v, k), x(v, k)});
        hi = std::max({hi, x0(v, k), x(v, k)});
      }
      b[k] = float(lo - pad);
      b[3 + k] = float(hi + pad);
    }
  };
  auto in_triangle = [&](int v, int t) { return tri_(t, 0) == v || tri_(t, 1) == v || tri_(t, 2) == v; };
  // In fixed chunks of the candidate list, each into its own list, joined in chunk order: the
  // same pairs in the same order on any thread count.
  constexpr size_t kChunk = 512;
  const size_t chunks = (tri_pairs.size() + kChunk - 1) / kChunk;
  if (chunk_pairs_.size() < chunks) chunk_pairs_.resize(chunks);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, chunks, 1), [&](const tbb::blocked_range<size_t>& br) {
    for (size_t c = br.begin(); c < br.end(); ++c) {
      std::vector<Pair>& found = chunk_pairs_[c];
      found.clear();
      const size_t end = std::min(tri_pairs.size(), (c + 1) * kChunk);
      for (size_t t = c * kChunk; t < end; ++t) {
        const auto [a, b] = tri_pairs[t];
        for (const auto& [p, q] : {std::pair<int, int>(a, b), std::pair<int, int>(b, a)})
          for (int k = owned_vertex_start_[size_t(p)]; k < owned_vertex_start_[size_t(p) + 1]; ++k) {
            const int v = owned_vertex_[size_t(k)];
            if (in_triangle(v, q)) continue;
            float vb[6];
            box_of({v}, vb);
            if (!boxes_overlap(vb, &tri_box_[size_t(6 * q)])) continue;
            found.push_back({PairKind::point_triangle, {v, tri_(q, 0), tri_(q, 1), tri_(q, 2)}});
          }
        for (int i = owned_edge_start_[size_t(a)]; i < owned_edge_start_[size_t(a) + 1]; ++i)
          for (int j = owned_edge_start_[size_t(b)]; j < owned_edge_start_[size_t(b) + 1]; ++j) {
            const auto [e0, e1] = edges_[size_t(owned_edge_[size_t(i)])];
            const auto [f0, f1] = edges_[size_t(owned_edge_[size_t(j)])];
            if (e0 == f0 || e0 == f1 || e1 == f0 || e1 == f1) continue;
            float eb[6], fb[6];
            box_of({e0, e1}, eb);
            box_of({f0, f1}, fb);
            if (!boxes_overlap(eb, fb)) continue;
            found.push_back({PairKind::edge_edge, {e0, e1, f0, f1}});
          }
      }
    }
  });
  pairs_.clear();
  for (size_t c = 0; c < chunks; ++c) pairs_.insert(pairs_.end(), chunk_pairs_[c].begin(), chunk_pairs_[c].end());
  // Which pairs each vertex is in (CSR), for gathering pushes and for re-testing pairs after a
  // vertex's step was cut.
  vertex_pair_start_.assign(size_t(n_vertices_) + 1, 0);
  for (const Pair& p : pairs_)
    for (int v : p.v) ++vertex_pair_start_[size_t(v) + 1];
  for (long v = 0; v < n_vertices_; ++v) vertex_pair_start_[size_t(v) + 1] += vertex_pair_start_[size_t(v)];
  vertex_pair_.resize(size_t(vertex_pair_start_.back()));
  std::vector<int> fill(vertex_pair_start_.begin(), vertex_pair_start_.end() - 1);
  for (size_t k = 0; k < pairs_.size(); ++k)
    for (int slot = 0; slot < 4; ++slot) vertex_pair_[size_t(fill[size_t(pairs_[k].v[slot])]++)] = int(4 * k + slot);
}

// The pair's closest points as weights of its four vertices: sum w_i x_i is the vector from the
// second primitive's closest point to the first's.
namespace {
double pair_weights(PairKind kind, const Vec3 x[4], double w[4]) {
  if (kind == PairKind::point_triangle) {
    Vec3 b;
    const double d2 = point_triangle_distance2(x[0], x[1], x[2], x[3], b);
    w[0] = 1;
    w[1] = -b[0];
    w[2] = -b[1];
    w[3] = -b[2];
    return std::sqrt(d2);
  }
  double s, t;
  const double d2 = edge_edge_distance2(x[0], x[1], x[2], x[3], s, t);
  w[0] = 1 - s;
  w[1] = s;
  w[2] = -(1 - t);
  w[3] = -t;
  return std::sqrt(d2);
}
}  // namespace

// Pairs closer than the thickness pushed apart along the line between their closest points,
// the move shared by their free vertices (an inelastic, position-level response), Jacobi passes
// averaged per vertex. A pair that has crossed since the start of the step is left to the
// continuous detection: pushing it "apart" would push it further through.
void SelfCollision::push_apart(const Positions& x0, Positions& x, const SelfCollisionOptions& o,
                               SelfCollisionReport& r) {
  // Scratch kept between steps: a fresh buffer this size would be paged in on every call.
  std::vector<Vec3>& delta = delta_;
  std::vector<char>& active = active_;
  if (delta.size() < 4 * pairs_.size()) delta.resize(4 * pairs_.size());
  active.assign(pairs_.size(), 0);
  for (int it = 0; it < o.proximity_iterations; ++it) {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, pairs_.size(), 256), [&](const tbb::blocked_range<size_t>& br) {
      for (size_t k = br.begin(); k < br.end(); ++k) {
        const Pair& p = pairs_[k];
        active[k] = 0;
        Vec3 xs[4], ys[4];
        for (int i = 0; i < 4; ++i) xs[i] = x.row(p.v[i]);
        if (apart_by_box(p.kind, xs, xs, o.thickness)) continue;  // not closer than the thickness
        for (int i = 0; i < 4; ++i) ys[i] = x0.row(p.v[i]);
        double w[4], w0[4];
        const double d = pair_weights(p.kind, xs, w);
        if (!(d < o.thickness) || d < 1e-12) continue;
        Vec3 dir = Vec3::Zero(), dir0 = Vec3::Zero();
        pair_weights(p.kind, ys, w0);
        for (int i = 0; i < 4; ++i) {
          dir += w[i] * xs[i];
          dir0 += w0[i] * ys[i];
        }
        if (dir.dot(dir0) <= 0) continue;  // crossed (or touching) since the start
        const Vec3 n = dir / d;
        double sum = 0;
        for (int i = 0; i < 4; ++i) sum += fixed_[size_t(p.v[i])] ? 0.0 : w[i] * w[i];
        if (sum <= 0) continue;
        const double lambda = (o.thickness - d) / sum;
        for (int i = 0; i < 4; ++i) delta[4 * k + size_t(i)] = fixed_[size_t(p.v[i])] ? Vec3::Zero() : Vec3(lambda * w[i] * n);
        active[k] = 1;
      }
    });
    int pushed = 0;
    for (char a : active) pushed += a;
    if (it == 0) r.pushed = pushed;
    if (pushed == 0) break;
    // Each vertex takes the mean of the pushes its active pairs ask of it, at most a thickness
    // (so it stays within the boxes the pairs were found in).
    tbb::parallel_for(tbb::blocked_range<long>(0, n_vertices_, 2048), [&](const tbb::blocked_range<long>& br) {
      for (long v = br.begin(); v < br.end(); ++v) {
        Vec3 sum = Vec3::Zero();
        int count = 0;
        for (int k = vertex_pair_start_[size_t(v)]; k < vertex_pair_start_[size_t(v) + 1]; ++k) {
          const int slot = vertex_pair_[size_t(k)];
          if (!active[size_t(slot / 4)]) continue;
          sum += delta[size_t(slot)];
          ++count;
        }
        if (count == 0) continue;
        Vec3 move = sum / count;
        const double len = move.norm();
        if (len > o.thickness) move *= o.thickness / len;
        x.row(v) += move.transpose();
      }
    });
  }
}

// Continuous collision detection over the pairs: a pair whose straight motion from x0 would
// come closer than the separation has the steps of its free vertices cut to before the contact,
// and every pair of a vertex whose step changed is tested again, until none is hit. Steps only
// shrink toward x0, which is free of self-intersections, so this ends with none.
void SelfCollision::stop_impacts(const Positions& x0, Positions& x, const SelfCollisionOptions& o,
                                 SelfCollisionReport& r) {
  // Scratch kept between calls (assign reuses the memory a fresh vector would page in anew).
  std::vector<double>& frac = frac_;
  std::vector<double>& toi = toi_;
  std::vector<int>& test = test_;
  std::vector<char>& cut = cut_;
  std::vector<char>& queued = queued_;
  std::vector<int>& changed_round = changed_round_;
  frac.assign(size_t(n_vertices_), 1.0);
  toi.assign(pairs_.size(), 1.0);
  test.resize(pairs_.size());
  std::iota(test.begin(), test.end(), 0);
  cut.assign(size_t(n_vertices_), 0);
  queued.assign(pairs_.size(), 0);
  changed_round.assign(size_t(n_vertices_), -1);
  std::vector<int> cut_list;
  auto at = [&](int v) {
    const Eigen::RowVector3d p = x0.row(v) + frac[size_t(v)] * (x.row(v) - x0.row(v));
    return Vec3(p.transpose());
  };
  for (int round = 0; round < 64 && !test.empty(); ++round) {
    r.rounds = round + 1;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, test.size(), 128), [&](const tbb::blocked_range<size_t>& br) {
      for (size_t i = br.begin(); i < br.end(); ++i) {
        const Pair& p = pairs_[size_t(test[i])];
        Vec3 s[4], d[4], e[4];
        for (int k = 0; k < 4; ++k) {
          s[k] = x0.row(p.v[k]);
          e[k] = at(p.v[k]);
          d[k] = e[k] - s[k];
        }
        // Primitives whose motions stay in boxes more than the separation apart never come that
        // close; the additive detection would still stop them early (it stops once a gap has
        // closed to a tenth), cutting motions that cannot collide.
        toi[size_t(test[i])] = apart_by_box(p.kind, s, e, o.separation) ? 1.0 : time_of_impact(p.kind, s, d, o.separation);
      }
    });
    std::vector<int> changed;
    for (const int k : test) {
      const double t = toi[size_t(k)];
      if (t >= 1) continue;
      // Nothing left to cut: every vertex pinned, or already where it started (a pair that starts
      // within the separation is hit whatever it does, even standing still).
      bool movable = false;
      for (const int v : pairs_[size_t(k)].v)
        movable |= !fixed_[size_t(v)] && frac[size_t(v)] > 0 && x.row(v) != x0.row(v);
      if (!movable) continue;
      ++r.impacts;
      // Stop where the pair is still apart (the detection's time is safe); a pair that keeps
      // being hit stops where it started.
      const double keep = round < 16 ? t : 0.0;
      for (const int v : pairs_[size_t(k)].v) {
        if (fixed_[size_t(v)] || frac[size_t(v)] == 0) continue;
        const double f = frac[size_t(v)] * keep;
        if (f < frac[size_t(v)]) {
          if (!cut[size_t(v)]) cut_list.push_back(v);
          cut[size_t(v)] = 1;
          frac[size_t(v)] = f;
          // Listed once a round however many of its pairs cut it: its pairs are queued from here.
          if (changed_round[size_t(v)] != round) {
            changed_round[size_t(v)] = round;
            changed.push_back(v);
          }
        }
      }
    }
    test.clear();
    for (const int v : changed)
      for (int k = vertex_pair_start_[size_t(v)]; k < vertex_pair_start_[size_t(v) + 1]; ++k) {
        const int pair = vertex_pair_[size_t(k)] / 4;
        if (!queued[size_t(pair)]) {
          queued[size_t(pair)] = 1;
          test.push_back(pair);
        }
      }
    std::sort(test.begin(), test.end());
    for (const int k : test) queued[size_t(k)] = 0;
  }
  for (const int v : cut_list) x.row(v) = at(v).transpose();
  r.stopped = int(cut_list.size());
}

void SelfCollision::broad_phase(const Positions& x0, const Positions& x, double pad, double cone) {
  refit(x0, x, pad, cone);
  // The top of the traversal splits it into subtrees and subtree pairs, walked in parallel, each
  // into its own list; sorted, the candidates are the same on any thread count.
  constexpr int kSplitLevels = 5;
  tri_pairs_.clear();
  jobs_.clear();
  self_test(0, tri_pairs_, &jobs_, kSplitLevels);
  if (job_pairs_.size() < jobs_.size()) job_pairs_.resize(jobs_.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, jobs_.size(), 1), [&](const tbb::blocked_range<size_t>& br) {
    for (size_t j = br.begin(); j < br.end(); ++j) {
      job_pairs_[j].clear();
      if (jobs_[j].b < 0)
        self_test(jobs_[j].a, job_pairs_[j]);
      else
        pair_test(jobs_[j].a, jobs_[j].b, job_pairs_[j]);
    }
  });
  for (size_t j = 0; j < jobs_.size(); ++j) tri_pairs_.insert(tri_pairs_.end(), job_pairs_[j].begin(), job_pairs_[j].end());
  tbb::parallel_sort(tri_pairs_.begin(), tri_pairs_.end());
  tri_pairs_.erase(std::unique(tri_pairs_.begin(), tri_pairs_.end()), tri_pairs_.end());
  collect_pairs(tri_pairs_, x0, x, pad);
}

SelfCollisionReport SelfCollision::resolve(const Positions& x0, Positions& x, const SelfCollisionOptions& o) {
  const auto t0 = Clock::now();
  SelfCollisionReport r;
  changed_.clear();
  check(x0.rows() == n_vertices_ && x.rows() == n_vertices_, "self-collision: positions do not fit the skin");
  const double pad = o.thickness + o.separation;
  const Positions before = x;
  const double cone = std::cos(o.cone_limit_deg * M_PI / 180.0);
  // The pairs near the step's motion, pushed apart where too close.
  broad_phase(x0, x, pad, cone);
  r.candidates = int(tri_pairs_.size());
  r.pairs = int(pairs_.size());
  if (!pairs_.empty()) push_apart(x0, x, o, r);
  // Then the motion as it now is, found again (the pushes and the cuts change which patches are
  // flat) and cut short where it would cross, until a search finds nothing to cut.
  for (int pass = 0; pass < 8; ++pass) {
    if (pass > 0) broad_phase(x0, x, pad, cone);
    const int impacts = r.impacts;
    if (!pairs_.empty()) stop_impacts(x0, x, o, r);
    if (r.impacts == impacts) break;
  }
  // The vertices the pushes or the cuts moved.
  changed_.clear();
  for (long v = 0; v < n_vertices_; ++v)
    if (x.row(v) != before.row(v)) changed_.push_back(int(v));
  r.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return r;
}

std::string SelfCollision::explain(int a, int b) const {
  int pa = -1, pb = -1;
  for (size_t i = 0; i < order_.size(); ++i) {
    if (order_[i] == a) pa = int(i);
    if (order_[i] == b) pb = int(i);
  }
  auto holds = [&](int n, int p) { return p >= nodes_[size_t(n)].first && p < nodes_[size_t(n)].first + nodes_[size_t(n)].count; };
  std::string out;
  int n = 0;
  while (true) {
    const Node& N = nodes_[size_t(n)];
    out += "node " + std::to_string(n) + " (" + std::to_string(N.count) + " tris, flat " + std::to_string(N.flat) +
           ", connected " + std::to_string(N.connected) + ", cos " + std::to_string(N.cos_half) + ") ";
    if (N.flat) return out + "-> skipped as flat";
    if (N.left < 0) return out + "-> same leaf";
    if (holds(N.left, pa) && holds(N.left, pb)) n = N.left;
    else if (holds(N.right, pa) && holds(N.right, pb)) n = N.right;
    else break;
  }
  const Node& N = nodes_[size_t(n)];
  int A = holds(N.left, pa) ? N.left : N.right, B = A == N.left ? N.right : N.left;
  while (true) {
    const Node &na = nodes_[size_t(A)], &nb = nodes_[size_t(B)];
    const bool overlap = na.lo[0] <= nb.hi[0] && nb.lo[0] <= na.hi[0] && na.lo[1] <= nb.hi[1] && nb.lo[1] <= na.hi[1] &&
                         na.lo[2] <= nb.hi[2] && nb.lo[2] <= na.hi[2];
    out += "| pair " + std::to_string(A) + "(" + std::to_string(na.count) + ") " + std::to_string(B) + "(" +
           std::to_string(nb.count) + ") overlap " + std::to_string(overlap) + " unionflat " +
           std::to_string(union_flat(A, B)) + " adjacent " + std::to_string(adjacent(A, B));
    if (!overlap) return out + " -> boxes apart";
    if (union_flat(A, B) && adjacent(A, B)) return out + " -> skipped as one flat patch";
    if (na.left < 0 && nb.left < 0) {
      return out + " -> leaves; triangle boxes overlap " +
             std::to_string(boxes_overlap(&tri_box_[size_t(6 * a)], &tri_box_[size_t(6 * b)]));
    }
    if (na.left < 0 || (nb.left >= 0 && nb.count > na.count))
      B = holds(nb.left, pb) ? nb.left : nb.right;
    else
      A = holds(na.left, pa) ? na.left : na.right;
  }
}

}  // namespace leman::model
