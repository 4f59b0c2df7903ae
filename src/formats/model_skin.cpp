#include "formats/model_skin.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "core/error.h"
#include "document/refine.h"
#include "mesh/alpha_wrap.h"
#include "mesh/remesh.h"

namespace leman::model {

ClosedSkin closed_skin(const mesh::TriMesh& source, const ClosedSkinOptions& opt) {
  check(opt.edge_length > 0 && std::isfinite(opt.edge_length), "skin: the edge length must be positive");
  ClosedSkin out;
  std::vector<int> label;
  const auto problem = mesh::closed_manifold_problem(source.vertices, source.triangles);
  const int parts = problem ? 0 : mesh::triangle_components(source.triangles, int(source.vertices.rows()), label);
  mesh::RemeshOptions ro;
  ro.edge_length = opt.edge_length;
  ro.progress = opt.progress;
  // A closed surface that encloses next to nothing (a triangle and its back face) is a sheet.
  const double volume = problem ? 0 : mesh::enclosed_volume(source.vertices, source.triangles);
  const double area = mesh::surface_area(source.vertices, source.triangles);
  const bool solid = std::abs(volume) > 1e-4 * std::pow(area, 1.5);
  if (!problem && parts == 1 && solid) {
    mesh::TriMesh closed = source;
    if (volume < 0)  // inside out: turn it
      closed.triangles.col(1).swap(closed.triangles.col(2));
    if (opt.keep_mesh) {
      out.mesh = closed;
      out.how = "the file's mesh as it is (a closed manifold)";
      return out;
    }
    out.mesh = mesh::isotropic_remesh(closed, ro);
    out.how = "the file's mesh (a closed manifold), remeshed";
    return out;
  }
  mesh::WrapOptions wo = mesh::wrap_options_for_edge_length(opt.edge_length);
  if (opt.wrap_alpha > 0) {
    check(std::isfinite(opt.wrap_alpha), "skin: the wrap's alpha must be a positive length");
    wo.offset *= opt.wrap_alpha / wo.alpha;
    wo.alpha = opt.wrap_alpha;
  }
  wo.max_faces = opt.max_faces;
  wo.progress = opt.progress;
  mesh::TriMesh wrap = mesh::alpha_wrap(source.vertices, source.triangles, wo);
  const mesh::CleanReport rep = mesh::clean(wrap);
  out.parts_dropped = rep.components_dropped;
  out.wrapped = true;
  out.offset = wo.offset;
  char how[200];
  std::snprintf(how, sizeof how, "an alpha wrap of the file's mesh (%s; alpha %.3g m, offset %.3g m), remeshed",
                problem ? problem->c_str() : parts > 1 ? "several parts" : "no volume", wo.alpha, wo.offset);
  out.how = how;
  out.mesh = mesh::isotropic_remesh(wrap, ro);
  return out;
}

namespace {

// Joints between a and b in the skeleton tree (0 for the same joint).
int hops(const Skeleton& sk, const std::vector<int>& depth, int a, int b) {
  int n = 0;
  while (a != b) {
    if (depth[size_t(a)] >= depth[size_t(b)]) a = sk.joints[size_t(a)].parent;
    else b = sk.joints[size_t(b)].parent;
    ++n;
    if (a < 0 || b < 0) return 1 << 20;  // two trees (never for a validated skeleton)
  }
  return n;
}

// Boundary edges a -> b of `m` (the triangle runs a -> b), keyed by b: the fill runs b -> a.
// Vertices that start two boundary edges (where loops touch) go to `pinched`.
std::map<int, int> boundary(const Triangles& f, std::vector<int>& pinched) {
  std::set<std::pair<int, int>> directed;
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k) directed.insert({f(t, k), f(t, (k + 1) % 3)});
  std::map<int, int> next;
  pinched.clear();
  for (const auto& e : directed)
    if (!directed.count({e.second, e.first}) && !next.emplace(e.second, e.first).second) pinched.push_back(e.second);
  return next;
}

// Closes every boundary loop of `m` by a fan around its centroid. The loops must be simple.
int fill_holes(mesh::TriMesh& m, std::map<int, int> next) {
  std::vector<Eigen::RowVector3i> tris;
  std::vector<Vec3> extra;
  int loops = 0;
  while (!next.empty()) {
    std::vector<int> loop = {next.begin()->first};
    for (int v = next.begin()->second; v != loop.front() && loop.size() <= next.size(); v = next.at(v)) {
      if (!next.count(v)) return -1;
      loop.push_back(v);
    }
    Vec3 c = Vec3::Zero();
    for (int v : loop) c += Vec3(m.vertices.row(v));
    c /= double(loop.size());
    const int ci = int(m.vertices.rows() + long(extra.size()));
    extra.push_back(c);
    for (size_t i = 0; i < loop.size(); ++i) {
      tris.emplace_back(loop[i], loop[(i + 1) % loop.size()], ci);
      next.erase(loop[i]);
    }
    ++loops;
  }
  const long nv = m.vertices.rows(), nt = m.triangles.rows();
  m.vertices.conservativeResize(nv + long(extra.size()), 3);
  for (size_t i = 0; i < extra.size(); ++i) m.vertices.row(nv + long(i)) = extra[i].transpose();
  m.triangles.conservativeResize(nt + long(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) m.triangles.row(nt + long(i)) = tris[i];
  return loops;
}

// The triangles of `f` not flagged in `drop`.
Triangles kept_triangles(const Triangles& f, const std::vector<char>& drop) {
  Triangles out(long(std::count(drop.begin(), drop.end(), 0)), 3);
  for (long t = 0, k = 0; t < f.rows(); ++t)
    if (!drop[size_t(t)]) out.row(k++) = f.row(t);
  return out;
}

// Flags every triangle touching a vertex in `verts`.
void drop_around(const Triangles& f, const std::vector<char>& verts, std::vector<char>& drop) {
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k)
      if (verts[size_t(f(t, k))]) drop[size_t(t)] = 1;
}

std::vector<int> joint_depths(const Skeleton& sk) {
  std::vector<int> depth(sk.joints.size(), 0);
  for (size_t j = 0; j < sk.joints.size(); ++j)
    depth[j] = sk.joints[j].parent < 0 ? 0 : depth[size_t(sk.joints[j].parent)] + 1;
  return depth;
}

// Connected patches of vertices sharing a link: the patch of each vertex, and each patch's
// size and link.
struct Patches {
  std::vector<int> of;
  std::vector<int> size, link;
};

Patches find_patches(const std::vector<std::vector<int>>& ring, const VecXi& link) {
  Patches P;
  P.of.assign(ring.size(), -1);
  for (size_t s = 0; s < ring.size(); ++s) {
    if (P.of[s] >= 0) continue;
    const int id = int(P.size.size());
    P.size.push_back(0);
    P.link.push_back(link[long(s)]);
    std::vector<int> todo = {int(s)};
    P.of[s] = id;
    while (!todo.empty()) {
      const int v = todo.back();
      todo.pop_back();
      ++P.size[size_t(id)];
      for (int w : ring[size_t(v)])
        if (P.of[size_t(w)] < 0 && link[w] == link[v]) {
          P.of[size_t(w)] = id;
          todo.push_back(w);
        }
    }
  }
  return P;
}

int find_root(std::vector<int>& parent, int x) {
  while (parent[size_t(x)] != x) x = parent[size_t(x)] = parent[size_t(parent[size_t(x)])];
  return x;
}

// The skin as one region: patches of vertices that share a joint, joined where they border a
// patch of a joint near it in the skeleton (fewer than `min_hops` apart), make clusters; the
// largest cluster is the body. Any other cluster - e.g. a bit of thigh nearest to a thumb that
// rested on it, bordered only by the thigh - takes, ring by ring from its rim, the joint most of
// its neighbours have, so no vertex is tied to a part it is not connected to.
void merge_stray_patches(const Triangles& f, const Skeleton& sk, int min_hops, VecXi& link) {
  const long n = link.size();
  const std::vector<int> depth = joint_depths(sk);
  std::vector<std::vector<int>> ring(static_cast<size_t>(n));
  for (const auto& [a, b] : mesh::unique_edges(f)) {
    ring[size_t(a)].push_back(b);
    ring[size_t(b)].push_back(a);
  }
  for (int round = 0; round < 64; ++round) {
    const Patches P = find_patches(ring, link);
    std::vector<int> cluster(P.size.size());
    for (size_t p = 0; p < cluster.size(); ++p) cluster[p] = int(p);
    for (long v = 0; v < n; ++v)
      for (int w : ring[size_t(v)]) {
        const int p = P.of[size_t(v)], q = P.of[size_t(w)];
        if (p != q && hops(sk, depth, P.link[size_t(p)], P.link[size_t(q)]) < min_hops)
          cluster[size_t(find_root(cluster, p))] = find_root(cluster, q);
      }
    std::map<int, long> cluster_size;
    for (size_t p = 0; p < P.size.size(); ++p) cluster_size[find_root(cluster, int(p))] += P.size[p];
    int body = -1;
    for (const auto& [c, sz] : cluster_size)
      if (body < 0 || sz > cluster_size[body]) body = c;
    bool changed = false;
    VecXi next = link;
    for (long v = 0; v < n; ++v) {
      const int p = P.of[size_t(v)];
      if (find_root(cluster, p) == body) continue;
      std::map<int, int> votes;
      for (int w : ring[size_t(v)])
        if (P.of[size_t(w)] != p) ++votes[link[w]];
      int best = link[v], bv = 0;
      for (const auto& [l, c] : votes)
        if (c > bv) {
          bv = c;
          best = l;
        }
      if (best != link[v]) {
        next[v] = best;
        changed = true;
      }
    }
    link = next;
    if (!changed) break;
  }
}

}  // namespace

Positions pushed_in(const mesh::TriMesh& m, double inset) {
  return m.vertices - inset * mesh::vertex_normals(m.vertices, m.triangles);
}

int cut_contacts(mesh::TriMesh& skin, const mesh::TriMesh& source, const SkinWeights& weights,
                 const Skeleton& sk, double edge_length, double inset, int min_hops) {
  const std::vector<int> depth = joint_depths(sk);
  const mesh::ClosestPoint surface(source.vertices, source.triangles);
  std::vector<int> label(size_t(skin.vertices.rows()));
  const Positions probe = pushed_in(skin, inset);
  for (long i = 0; i < skin.vertices.rows(); ++i) {
    const mesh::SurfacePoint sp = surface.closest(probe.row(i));
    int corner = 0;
    sp.bary.maxCoeff(&corner);
    label[size_t(i)] = weights.dominant(source.triangles(sp.triangle, corner));
  }
  std::vector<char> drop(size_t(skin.triangles.rows()), 0);
  for (long t = 0; t < skin.triangles.rows(); ++t) {
    const int a = label[size_t(skin.triangles(t, 0))], b = label[size_t(skin.triangles(t, 1))],
              c = label[size_t(skin.triangles(t, 2))];
    drop[size_t(t)] = hops(sk, depth, a, b) >= min_hops || hops(sk, depth, b, c) >= min_hops ||
                      hops(sk, depth, a, c) >= min_hops;
  }
  if (std::find(drop.begin(), drop.end(), 1) == drop.end()) return 0;
  // A ring more around the cut, and more where holes touch, until every hole is a simple loop.
  std::vector<char> near(size_t(skin.vertices.rows()), 0);
  for (long t = 0; t < skin.triangles.rows(); ++t)
    for (int k = 0; k < 3; ++k) near[size_t(skin.triangles(t, k))] |= drop[size_t(t)];
  drop_around(skin.triangles, near, drop);
  mesh::TriMesh cut;
  cut.vertices = skin.vertices;
  std::map<int, int> next;
  for (int round = 0;; ++round) {
    cut.triangles = kept_triangles(skin.triangles, drop);
    std::vector<int> pinched;
    next = boundary(cut.triangles, pinched);
    if (pinched.empty()) break;
    if (round == 8 || cut.triangles.rows() == 0) return 0;
    std::fill(near.begin(), near.end(), 0);
    for (int v : pinched) near[size_t(v)] = 1;
    drop_around(skin.triangles, near, drop);
  }
  const int loops = fill_holes(cut, next);
  if (loops <= 0) return 0;
  try {
    mesh::clean(cut);
    if (mesh::closed_manifold_problem(cut.vertices, cut.triangles)) return 0;
    mesh::RemeshOptions ro;
    ro.edge_length = edge_length;
    cut = mesh::isotropic_remesh(cut, ro);
  } catch (const Error&) {
    return 0;  // keep the fused skin rather than none
  }
  skin = std::move(cut);
  return loops;
}

SkinRest skin_layers_from_weights(const Scene& scene, const mesh::TriMesh& source,
                                  const SkinWeights& weights, mesh::TriMesh skin, double inset) {
  const Skeleton& sk = scene.skeleton;
  check(long(weights.start.size()) == source.vertices.rows() + 1, "skin: one weight row per source vertex");
  const std::vector<Iso3> rest = sk.forward(sk.rest_pose());
  const long n = source.vertices.rows();
  SkinRest from;
  from.mesh = source;
  from.area = mesh::vertex_areas(source.vertices, source.triangles);
  from.fat = VecX::Constant(n, scene.fat.thickness);
  from.tissue_stiffness = VecX::Constant(n, scene.tissue.stiffness);
  from.tissue_damping = VecX::Constant(n, scene.tissue.damping);
  from.anchor_link.resize(n);
  from.anchor_local.resize(n, 3);
  for (long i = 0; i < n; ++i) {
    const int j = weights.dominant(i);
    from.anchor_link[i] = j;
    from.anchor_local.row(i) = (rest[size_t(j)].inverse() * Vec3(source.vertices.row(i))).transpose();
  }
  from.pin_link = VecXi::Constant(n, -1);
  from.pin_local = Positions::Zero(n, 3);
  mesh::reorder_spatially(skin);
  // Each vertex takes the layers of the source nearest to a point just inside it, so where two
  // parts touch it takes its own part's.
  mesh::TriMesh probe = skin;
  probe.vertices = pushed_in(skin, inset);
  SkinRest to = transfer_layers(from, probe, sk);
  to.mesh = skin;
  to.area = mesh::vertex_areas(skin.vertices, skin.triangles);
  merge_stray_patches(to.mesh.triangles, sk, 4, to.anchor_link);
  // The anchor is the vertex itself (the skin rests where it is); only the link comes over.
  for (long i = 0; i < to.mesh.vertices.rows(); ++i)
    to.anchor_local.row(i) = (rest[size_t(to.anchor_link[i])].inverse() * Vec3(to.mesh.vertices.row(i))).transpose();
  return to;
}

}  // namespace leman::model
