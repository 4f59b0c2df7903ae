// The skin never passes through itself. A bounding-volume hierarchy over the skin's triangles
// (built once on the rest mesh, refitted every step over the step's sweep) with normal cones
// skips the patches that cannot fold onto themselves (Volino & Thalmann 1994); the pairs left -
// a vertex against a triangle, an edge against an edge - are pushed apart where they come
// closer than the skin's contact thickness, and continuous collision detection then stops short
// any motion that would still cross, so a step that starts free of self-intersections ends free
// of them.
#pragma once
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "core/types.h"
#include "sim/proximity.h"

namespace leman::model {

struct SelfCollisionOptions {
  double thickness = 0.001;       ///< m: skin parts that share no vertex are pushed this far apart
  double separation = 1e-5;       ///< m: the least distance continuous detection keeps
  int proximity_iterations = 2;   ///< Jacobi passes of the push apart
  double cone_limit_deg = 80;     ///< a connected patch whose normals stay this close to one axis is skipped
};

/// What one resolve did.
struct SelfCollisionReport {
  int candidates = 0;  ///< triangle pairs left by the hierarchy
  int pairs = 0;       ///< vertex-triangle and edge-edge pairs tested
  int pushed = 0;      ///< pairs closer than the thickness, pushed apart
  int impacts = 0;     ///< pairs whose motion would still have crossed
  int stopped = 0;     ///< vertices whose step was cut short
  int rounds = 0;      ///< rounds of continuous detection
  double ms = 0;
};

class SelfCollision {
 public:
  /// The hierarchy of `triangles` built on `rest` (which must hold no self-intersection);
  /// `fixed` vertices (pinned: they follow their link) are never moved.
  SelfCollision(const Triangles& triangles, const Positions& rest, const std::vector<char>& fixed);

  /// `x0`: the skin at the start of the step, free of self-intersections; `x`: where the step
  /// took it. Moves `x` so that the straight motion from `x0` crosses nothing: parts closer than
  /// the thickness are pushed apart, then every vertex of a pair that would still cross has its
  /// step cut to before the contact. Deterministic on any thread count.
  SelfCollisionReport resolve(const Positions& x0, Positions& x, const SelfCollisionOptions& options);

  /// The vertices whose position the last resolve changed.
  const std::vector<int>& changed() const { return changed_; }
  /// Whether the last resolve's hierarchy passed triangles a and b as a candidate pair.
  bool candidate(int a, int b) const {
    return std::binary_search(tri_pairs_.begin(), tri_pairs_.end(), std::pair<int, int>(std::min(a, b), std::max(a, b)));
  }
  size_t node_count() const { return nodes_.size(); }
  /// Why the last resolve's hierarchy passed or skipped triangles a and b (for diagnostics).
  std::string explain(int a, int b) const;

 private:
  struct Node {
    float lo[3], hi[3];
    float axis[3];
    float cos_half;      // the normal cone: every normal within acos(cos_half) of axis
    int left = -1, right = -1;
    int first = 0, count = 0;  // leaves: triangles order_[first, first + count)
    int boundary = 0, boundary_count = 0;  // edges shared with triangles outside the node
    bool connected = false;
    bool flat = false;   // this step: connected and its cone within the limit
  };
  struct Pair {
    PairKind kind;
    int v[4];
  };
  void build_tree(const Positions& rest);
  void describe_nodes();
  bool leaf_connected(const Node& n) const;
  static bool shares(const std::vector<int>& a, const std::vector<int>& b);
  void refit(const Positions& x0, const Positions& x, double pad, double cone_cos);
  void broad_phase(const Positions& x0, const Positions& x, double pad, double cone_cos);
  struct Job {
    int a, b;  // a subtree (b < 0) or a pair of subtrees, whose candidates one task collects
  };
  // The candidate triangle pairs under a node, or between two nodes; with `plan`, the walk stops
  // `split` levels down and lists what is left there as jobs instead.
  void self_test(int node, std::vector<std::pair<int, int>>& out, std::vector<Job>* plan = nullptr,
                 int split = 0) const;
  void pair_test(int a, int b, std::vector<std::pair<int, int>>& out, std::vector<Job>* plan = nullptr,
                 int split = 0) const;
  bool adjacent(int a, int b) const;
  bool union_flat(int a, int b) const;
  void leaf_pairs(int a, int b, std::vector<std::pair<int, int>>& out) const;
  void collect_pairs(const std::vector<std::pair<int, int>>& tri_pairs, const Positions& x0, const Positions& x,
                     double pad);
  void push_apart(const Positions& x0, Positions& x, const SelfCollisionOptions& o, SelfCollisionReport& r);
  void stop_impacts(const Positions& x0, Positions& x, const SelfCollisionOptions& o, SelfCollisionReport& r);

  Triangles tri_;
  long n_vertices_;
  std::vector<char> fixed_;
  std::vector<std::pair<int, int>> edges_;
  std::vector<int> tri_edges_;  // three edge ids per triangle
  std::vector<int> owned_vertex_start_, owned_vertex_;  // CSR: each vertex listed under one triangle
  std::vector<int> owned_edge_start_, owned_edge_;      // each edge under one triangle
  std::vector<Node> nodes_;
  std::vector<int> order_;       // triangles in leaf order
  std::vector<int> boundary_;    // nodes' boundary edges, sorted per node
  // Per step.
  std::vector<float> tri_box_;   // six floats per triangle: swept, padded
  std::vector<float> normal_;    // per triangle: unit N0, M, N1 (the normal's Bernstein terms over the step)
  float cone_cos_ = 0;
  std::vector<std::pair<int, int>> tri_pairs_;
  std::vector<Pair> pairs_;
  std::vector<Job> jobs_;                                 // the traversal's parallel tasks
  std::vector<std::vector<std::pair<int, int>>> job_pairs_;  // each task's candidates
  std::vector<std::vector<Pair>> chunk_pairs_;            // each chunk's vertex and edge pairs
  std::vector<int> vertex_pair_start_, vertex_pair_;  // CSR: each vertex's (pair * 4 + slot)
  std::vector<int> changed_;
  // Scratch of push_apart and stop_impacts, kept so that a step does not page in fresh memory.
  std::vector<Vec3> delta_;
  std::vector<char> active_, cut_, queued_;
  std::vector<double> frac_, toi_;
  std::vector<int> test_, changed_round_;
};

}  // namespace leman::model
