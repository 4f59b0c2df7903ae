#include "formats/model_rig.h"

#include <algorithm>
#include <cstdint>
#include <cmath>
#include <map>
#include <unordered_map>
#include <unordered_set>

#include "core/error.h"
#include "formats/bvh.h"
#include "formats/dof_fit.h"

namespace leman::model {
namespace {

constexpr double kMaxCoordinate = 1e9;  // the scene reader's range for positions (m)
constexpr double kWideLimit = 7200;     // the scene reader's DOF limit range (degrees)
constexpr size_t kMaxKeys = 100'000;    // the scene reader's key count limit

Mat3 nearest_rotation(const Mat3& m) {
  Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 r = svd.matrixU() * svd.matrixV().transpose();
  if (r.determinant() < 0) r = -r;
  return r;
}

Vec3 translation(const Mat4& m) { return m.block<3, 1>(0, 3); }

// The file's node tree with its derived data.
struct Tree {
  std::vector<Mat4> global;             // node transforms composed (file units)
  std::vector<std::vector<int>> children;
  std::vector<int> mesh_node;           // the first node placing each mesh, -1 if none
};

Tree make_tree(const ModelFile& f) {
  Tree t;
  const size_t n = f.nodes.size();
  t.global.resize(n);
  t.children.resize(n);
  t.mesh_node.assign(f.meshes.size(), -1);
  for (size_t i = 0; i < n; ++i) {
    const ModelNode& node = f.nodes[i];
    t.global[i] = node.parent < 0 ? node.local : Mat4(t.global[size_t(node.parent)] * node.local);
    if (node.parent >= 0) t.children[size_t(node.parent)].push_back(int(i));
    for (int m : node.meshes)
      if (t.mesh_node[size_t(m)] < 0) t.mesh_node[size_t(m)] = int(i);
  }
  return t;
}

// Bind transforms of the bones under the two conventions, scored by how far they fall from the
// node tree's own transforms and from each other across meshes; returns whether the mesh node's
// transform is part of the bind (FBX) and the binds (file units) of every bone node.
bool choose_bind(const ModelFile& f, const Tree& t, std::vector<Mat4>& bind, std::vector<char>& is_bone) {
  const size_t n = f.nodes.size();
  double score[2] = {0, 0};
  std::vector<Mat4> first[2] = {std::vector<Mat4>(n), std::vector<Mat4>(n)};
  std::vector<char> seen[2] = {std::vector<char>(n, 0), std::vector<char>(n, 0)};
  for (size_t m = 0; m < f.meshes.size(); ++m) {
    const Mat4 mesh = t.mesh_node[m] >= 0 ? t.global[size_t(t.mesh_node[m])] : Mat4::Identity();
    for (const ModelBone& b : f.meshes[m].bones) {
      if (!(std::abs(b.offset.determinant()) > 1e-300)) continue;
      const Mat4 inv = b.offset.inverse();
      for (int c = 0; c < 2; ++c) {
        const Mat4 cand = c == 0 ? inv : Mat4(mesh * inv);
        score[c] += (translation(cand) - translation(t.global[size_t(b.node)])).norm();
        if (seen[c][size_t(b.node)]) {
          score[c] += (translation(cand) - translation(first[c][size_t(b.node)])).norm();
        } else {
          seen[c][size_t(b.node)] = 1;
          first[c][size_t(b.node)] = cand;
        }
      }
    }
  }
  const int c = score[1] <= score[0] ? 1 : 0;
  bind = first[c];
  is_bone = seen[c];
  return c == 1;
}

// Joints: bone nodes and their ancestors (the file's root node only when it is a bone itself).
std::vector<char> joint_nodes(const ModelFile& f, const std::vector<char>& is_bone) {
  std::vector<char> joint(f.nodes.size(), 0);
  for (size_t i = f.nodes.size(); i-- > 0;) {
    if (!is_bone[i] && !joint[i]) continue;
    joint[i] = 1;
    for (int p = f.nodes[i].parent; p > 0 && !joint[size_t(p)]; p = f.nodes[size_t(p)].parent) joint[size_t(p)] = 1;
  }
  return joint;
}

// Bind transforms of every node: bones from their offsets, other joints from a child joint's
// bind and local transform, everything else from its parent's bind and its own local transform.
void complete_bind(const ModelFile& f, const Tree& t, const std::vector<char>& is_bone,
                   const std::vector<char>& joint, std::vector<Mat4>& bind) {
  const size_t n = f.nodes.size();
  std::vector<char> known = is_bone;
  for (size_t i = n; i-- > 0;) {
    if (!joint[i] || known[i]) continue;
    for (int c : t.children[i])
      if (joint[size_t(c)] && known[size_t(c)] && std::abs(f.nodes[size_t(c)].local.determinant()) > 1e-300) {
        bind[i] = bind[size_t(c)] * f.nodes[size_t(c)].local.inverse();
        known[i] = 1;
        break;
      }
  }
  for (size_t i = 0; i < n; ++i) {
    if (known[i]) continue;
    const int p = f.nodes[i].parent;
    bind[i] = p < 0 ? f.nodes[i].local : Mat4(bind[size_t(p)] * f.nodes[i].local);
    known[i] = 1;
  }
}

struct Joints {
  std::vector<int> of_node;   // skeleton joint index of each node, -1 if none
  std::vector<int> node;      // node of each skeleton joint, -1 for a made-up root
  std::vector<Mat3> rest_rotation;  // world rotation of each joint at rest
  int main_top = -1;          // the top joint whose travel moves a made-up root
};

Joints make_skeleton(const ModelFile& f, const std::vector<char>& joint, const std::vector<Mat4>& bind,
                     double scale, Skeleton& sk, std::vector<std::string>& warnings) {
  const size_t n = f.nodes.size();
  Joints J;
  J.of_node.assign(n, -1);
  std::vector<int> joint_parent(n, -1);  // nearest joint ancestor node
  std::vector<int> tops;
  std::vector<long> descendants(n, 0);
  for (size_t i = 0; i < n; ++i) {
    const int p = f.nodes[i].parent;
    joint_parent[i] = p < 0 ? -1 : (joint[size_t(p)] ? p : joint_parent[size_t(p)]);
    if (joint[i] && joint_parent[i] < 0) tops.push_back(int(i));
  }
  for (size_t i = n; i-- > 0;)
    if (joint[i] && joint_parent[i] >= 0) descendants[size_t(joint_parent[i])] += 1 + descendants[i];
  const bool made_up_root = tops.size() != 1;
  std::unordered_set<std::string> names;
  if (made_up_root) {
    Joint root;
    root.name = "root";
    root.translate = true;
    sk.joints.push_back(root);
    J.node.push_back(-1);
    J.rest_rotation.push_back(Mat3::Identity());
    names.insert("root");
    for (int t : tops)
      if (J.main_top < 0 || descendants[size_t(t)] > descendants[size_t(J.main_top)]) J.main_top = t;
  }
  std::vector<Vec3> rest_pos = {Vec3::Zero()};
  for (size_t i = 0; i < n; ++i) {
    if (!joint[i]) continue;
    if (sk.joints.size() >= size_t(kMaxSceneJoints))
      throw Error("the model has more than " + std::to_string(kMaxSceneJoints) + " joints");
    const Mat3 lin = bind[i].block<3, 3>(0, 0);
    const Vec3 s(lin.col(0).norm(), lin.col(1).norm(), lin.col(2).norm());
    if ((s - s.mean() * Vec3::Ones()).cwiseAbs().maxCoeff() > 1e-3 * s.mean())
      warnings.push_back("node '" + f.nodes[i].name + "' is scaled unevenly; the joint keeps its rotation only");
    const Mat3 R = nearest_rotation(lin);
    const Vec3 p = translation(bind[i]) * scale;
    Joint j;
    j.name = f.nodes[i].name;
    if (j.name.empty() || names.count(j.name)) j.name = "joint_" + std::to_string(sk.joints.size());
    names.insert(j.name);
    const int pj = joint_parent[i] >= 0 ? J.of_node[size_t(joint_parent[i])] : (made_up_root ? 0 : -1);
    j.parent = pj;
    const Mat3 PR = pj >= 0 ? J.rest_rotation[size_t(pj)] : Mat3::Identity();
    const Vec3 pp = pj >= 0 ? rest_pos[size_t(pj)] : Vec3::Zero();
    j.offset = PR.transpose() * (p - pp);
    j.rest_rotation = euler_xyz_deg_of(PR.transpose() * R);
    for (char a : {'x', 'y', 'z'}) j.dofs.push_back({a, -180.0, 180.0});
    j.translate = pj < 0;
    J.of_node[i] = int(sk.joints.size());
    J.node.push_back(int(i));
    J.rest_rotation.push_back(pj >= 0 ? Mat3(PR * euler_xyz_deg(j.rest_rotation)) : Mat3(euler_xyz_deg(j.rest_rotation)));
    sk.joints.push_back(j);
    if (rest_pos.size() < sk.joints.size()) rest_pos.resize(sk.joints.size());
    rest_pos[sk.joints.size() - 1] = p;
  }
  if (sk.joints.empty()) {  // no bones: one root joint
    Joint root;
    root.name = "root";
    root.translate = true;
    sk.joints.push_back(root);
    J.node.push_back(-1);
    J.rest_rotation.push_back(Mat3::Identity());
  }
  return J;
}

// Quantised position, for welding.
struct Key3 {
  long long x, y, z;
  bool operator==(const Key3& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct Key3Hash {
  size_t operator()(const Key3& k) const {
    // In unsigned arithmetic: a far vertex's key times the prime may pass a signed integer.
    return size_t(uint64_t(k.x) * 73856093ULL) ^ size_t(uint64_t(k.y) * 19349663ULL) ^ size_t(uint64_t(k.z) * 83492791ULL);
  }
};

// The nearest joint above a node (rigid meshes ride on it), else joint 0.
int joint_above(const ModelFile& f, const Joints& J, int node) {
  for (int p = node; p >= 0; p = f.nodes[size_t(p)].parent)
    if (J.of_node[size_t(p)] >= 0) return J.of_node[size_t(p)];
  return 0;
}

void weld_meshes(const ModelFile& f, const Tree& t, const std::vector<Mat4>& bind, bool mesh_node_in_bind,
                 const Joints& J, double scale, ModelRig& out) {
  // World positions of every mesh vertex at the bind pose.
  std::vector<Positions> world(f.meshes.size());
  std::vector<char> mirrored(f.meshes.size(), 0);  // placed by a reflection: winding flips
  Box3 box;
  for (size_t m = 0; m < f.meshes.size(); ++m) {
    const ModelMesh& mesh = f.meshes[m];
    const int node = t.mesh_node[m];
    const bool skinned = !mesh.bones.empty();
    if (mesh.triangles.rows() == 0 || (node < 0 && !skinned)) continue;
    Mat4 place = Mat4::Identity();
    if (skinned && mesh_node_in_bind && node >= 0) place = t.global[size_t(node)];
    if (!skinned) place = bind[size_t(node)];
    mirrored[m] = place.block<3, 3>(0, 0).determinant() < 0;
    world[m].resize(mesh.vertices.rows(), 3);
    for (long v = 0; v < mesh.vertices.rows(); ++v) {
      const Vec3 p = (place.block<3, 3>(0, 0) * Vec3(mesh.vertices.row(v)) + translation(place)) * scale;
      if (!p.allFinite() || p.cwiseAbs().maxCoeff() > kMaxCoordinate)
        throw Error("mesh '" + mesh.name + "' vertex " + std::to_string(v) +
                    " lies beyond 1e9 m or is not finite once placed and scaled");
      world[m].row(v) = p.transpose();
      box.extend(p);
    }
  }
  if (box.empty()) throw Error("the file holds no triangle meshes");
  const double q = std::max((box.max - box.min).maxCoeff() * 1e-7, 1e-12);
  std::unordered_map<Key3, int, Key3Hash> weld;
  std::vector<Vec3> verts;
  std::vector<Eigen::RowVector3i> tris;
  std::vector<std::map<int, double>> w;
  for (size_t m = 0; m < f.meshes.size(); ++m) {
    if (world[m].rows() == 0) continue;
    const ModelMesh& mesh = f.meshes[m];
    std::vector<int> id(size_t(mesh.vertices.rows()));
    for (long v = 0; v < mesh.vertices.rows(); ++v) {
      const Vec3 p = world[m].row(v);
      const Key3 k{std::llround(p.x() / q), std::llround(p.y() / q), std::llround(p.z() / q)};
      auto [it, fresh] = weld.emplace(k, int(verts.size()));
      if (fresh) {
        verts.push_back(p);
        w.emplace_back();
      }
      id[size_t(v)] = it->second;
    }
    for (long i = 0; i < mesh.triangles.rows(); ++i) {
      const int a = id[size_t(mesh.triangles(i, 0))], b = id[size_t(mesh.triangles(i, 1))],
                c = id[size_t(mesh.triangles(i, 2))];
      if (a != b && b != c && a != c) tris.emplace_back(a, mirrored[m] ? c : b, mirrored[m] ? b : c);
    }
    if (mesh.bones.empty()) {
      const int j = joint_above(f, J, t.mesh_node[m]);
      for (int v : id) w[size_t(v)][j] += 1.0;
    }
    for (const ModelBone& b : mesh.bones) {
      const int j = J.of_node[size_t(b.node)];
      if (j < 0) continue;
      for (const auto& [v, x] : b.weights)
        if (x > 0) w[size_t(id[size_t(v)])][j] += x;
    }
  }
  if (tris.empty()) throw Error("the file holds no triangle meshes");
  out.mesh.vertices.resize(long(verts.size()), 3);
  for (size_t i = 0; i < verts.size(); ++i) out.mesh.vertices.row(long(i)) = verts[i].transpose();
  out.mesh.triangles.resize(long(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) out.mesh.triangles.row(long(i)) = tris[i];
  // Weights, normalised; a vertex no bone holds goes to the joint nearest to it.
  std::vector<Vec3> joint_pos = [&] {
    std::vector<Vec3> p;
    for (const Iso3& x : out.skeleton.forward(out.skeleton.rest_pose())) p.push_back(x.translation());
    return p;
  }();
  SkinWeights& sw = out.weights;
  long orphans = 0;
  for (size_t v = 0; v < verts.size(); ++v) {
    double sum = 0;
    for (const auto& [j, x] : w[v]) sum += x;
    if (!(sum > 0)) {
      int best = 0;
      for (size_t j = 1; j < joint_pos.size(); ++j)
        if ((joint_pos[j] - verts[v]).squaredNorm() < (joint_pos[size_t(best)] - verts[v]).squaredNorm()) best = int(j);
      w[v] = {{best, 1.0}};
      sum = 1;
      ++orphans;
    }
    for (const auto& [j, x] : w[v]) {
      sw.joint.push_back(j);
      sw.weight.push_back(x / sum);
    }
    sw.start.push_back(int(sw.joint.size()));
  }
  if (orphans > 0 && !f.meshes.empty())
    out.warnings.push_back(std::to_string(orphans) + " vertices carry no bone weight; each goes to its nearest joint");
}

// --- animation ---

template <class V>
size_t key_at(const std::vector<TimedKey<V>>& keys, double t) {
  const auto it = std::upper_bound(keys.begin(), keys.end(), t, [](double x, const TimedKey<V>& k) { return x < k.time; });
  return size_t(it - keys.begin());  // first key after t
}

Vec3 lerp_keys(const std::vector<TimedKey<Vec3>>& keys, double t) {
  const size_t i = key_at(keys, t);
  if (i == 0) return keys.front().value;
  if (i == keys.size()) return keys.back().value;
  const auto& a = keys[i - 1];
  const auto& b = keys[i];
  const double u = b.time > a.time ? (t - a.time) / (b.time - a.time) : 0.0;
  return (1 - u) * a.value + u * b.value;
}

Eigen::Quaterniond quat(const Eigen::Vector4d& q) {
  Eigen::Quaterniond r(q[0], q[1], q[2], q[3]);
  return r.norm() > 1e-12 ? r.normalized() : Eigen::Quaterniond::Identity();
}

Eigen::Quaterniond slerp_keys(const std::vector<TimedKey<Eigen::Vector4d>>& keys, double t) {
  const size_t i = key_at(keys, t);
  if (i == 0) return quat(keys.front().value);
  if (i == keys.size()) return quat(keys.back().value);
  const auto& a = keys[i - 1];
  const auto& b = keys[i];
  const double u = b.time > a.time ? (t - a.time) / (b.time - a.time) : 0.0;
  return quat(a.value).slerp(u, quat(b.value));
}

// A node's local transform at time t: its channel's keys (T * R * S), or its own transform for
// what the channel leaves out.
Mat4 local_at(const ModelNode& node, const ModelChannel* ch, double t) {
  if (!ch) return node.local;
  const Mat3 lin = node.local.block<3, 3>(0, 0);
  const Vec3 T = ch->position.empty() ? translation(node.local) : lerp_keys(ch->position, t);
  const Mat3 R = ch->rotation.empty() ? nearest_rotation(lin) : Mat3(slerp_keys(ch->rotation, t).toRotationMatrix());
  const Vec3 S = ch->scaling.empty() ? Vec3(lin.col(0).norm(), lin.col(1).norm(), lin.col(2).norm())
                                     : lerp_keys(ch->scaling, t);
  Mat4 m = Mat4::Identity();
  m.block<3, 3>(0, 0) = R * S.asDiagonal();
  m.block<3, 1>(0, 3) = T;
  return m;
}

// Sample times (ticks): every key time of the animation, at least 1 / key_rate s apart, the
// first and the last always kept, at most kMaxKeys.
std::vector<double> sample_times(const ModelAnimation& a, double tps, double key_rate) {
  std::vector<double> all;
  for (const ModelChannel& c : a.channels) {
    for (const auto& k : c.position) all.push_back(k.time);
    for (const auto& k : c.rotation) all.push_back(k.time);
    for (const auto& k : c.scaling) all.push_back(k.time);
  }
  if (all.empty()) return {0.0};
  std::sort(all.begin(), all.end());
  const double span = all.back() - all.front();
  double gap = key_rate > 0 ? tps / key_rate : 0;
  gap = std::max(gap, span / double(kMaxKeys - 1));
  std::vector<double> out = {all.front()};
  for (double t : all)
    if (t - out.back() >= gap) out.push_back(t);
  if (all.back() > out.back()) {
    if (out.size() > 1 && all.back() - out.back() < 0.5 * gap) out.back() = all.back();
    else out.push_back(all.back());
  }
  return out;
}

void key_animation(const ModelFile& f, const Joints& J, const std::vector<Mat4>& bind, const ModelRigOptions& opt,
                   ModelRig& out) {
  const ModelAnimation& a = f.animations[size_t(opt.animation)];
  double tps = a.ticks_per_second;
  if (!(tps > 0)) {
    tps = 25;
    out.warnings.push_back("animation '" + a.name + "' gives no ticks per second; 25 assumed");
  }
  std::vector<const ModelChannel*> channel(f.nodes.size(), nullptr);
  for (const ModelChannel& c : a.channels)
    if (!channel[size_t(c.node)]) channel[size_t(c.node)] = &c;
  Skeleton& sk = out.skeleton;
  std::vector<Joint> wide;
  for (const Joint& j : sk.joints) wide.push_back(with_limits(j, -kWideLimit, kWideLimit));
  std::vector<long> first_dof(sk.joints.size());
  for (size_t i = 0, k = 0; i < sk.joints.size(); k += sk.joints[i].dofs.size(), ++i) first_dof[i] = long(k);
  VecX theta = VecX::Zero(sk.dof_count());
  const std::vector<double> times = sample_times(a, tps, opt.key_rate);
  const double size = [&] {
    Box3 b;
    for (long i = 0; i < out.mesh.vertices.rows(); ++i) b.extend(Vec3(out.mesh.vertices.row(i)));
    return (b.max - b.min).maxCoeff();
  }();
  double worst_drift = 0;
  std::string worst_joint;
  std::vector<Mat4> G(f.nodes.size());
  std::vector<Mat3> world_R(sk.joints.size());
  std::vector<Vec3> world_p(sk.joints.size());
  for (double t : times) {
    for (size_t i = 0; i < f.nodes.size(); ++i) {
      const Mat4 l = local_at(f.nodes[i], channel[i], t);
      G[i] = f.nodes[i].parent < 0 ? l : Mat4(G[size_t(f.nodes[i].parent)] * l);
    }
    KeyPosture key;
    key.time = (t - times.front()) / tps;
    for (size_t j = 0; j < sk.joints.size(); ++j) {
      const Joint& jt = sk.joints[j];
      const int node = J.node[j];
      const Mat3 parent_R = jt.parent >= 0 ? world_R[size_t(jt.parent)] : Mat3::Identity();
      const Vec3 parent_p = jt.parent >= 0 ? world_p[size_t(jt.parent)] : Vec3::Zero();
      Vec3 root = Vec3::Zero();
      if (jt.translate) {
        const int from = node >= 0 ? node : J.main_top;
        if (from >= 0) root = (translation(G[size_t(from)]) - translation(bind[size_t(from)])) * opt.scale;
        key.root = root;
      }
      Mat3 R = parent_R * euler_xyz_deg(jt.rest_rotation);
      if (node >= 0 && !jt.dofs.empty()) {
        // The bone's turn since the bind pose, D = G(t) * bind^-1, carried onto the joint's rest frame.
        const Mat3 D = nearest_rotation(G[size_t(node)].block<3, 3>(0, 0) * bind[size_t(node)].block<3, 3>(0, 0).inverse());
        const Mat3 local = R.transpose() * D * J.rest_rotation[j];
        std::vector<double> th(jt.dofs.size());
        for (size_t d = 0; d < th.size(); ++d) th[d] = theta[first_dof[j] + long(d)];
        th = fit_dofs(wide[j], local, th);
        for (size_t d = 0; d < th.size(); ++d) {
          theta[first_dof[j] + long(d)] = th[d];
          R = R * axis_rotation_deg(jt.dofs[d].axis, th[d]);
        }
        key.joints[jt.name] = th;
      }
      world_R[j] = R;
      world_p[j] = parent_p + parent_R * (jt.offset + root);
      if (node >= 0) {
        const double drift = (world_p[j] - translation(G[size_t(node)]) * opt.scale).norm();
        if (drift > worst_drift) {
          worst_drift = drift;
          worst_joint = jt.name;
        }
      }
    }
    out.animation.keys.push_back(std::move(key));
  }
  if (worst_drift > 0.02 * size)
    out.warnings.push_back("animation '" + a.name + "' moves joints away from their parents (up to " +
                           std::to_string(worst_drift) + " m at '" + worst_joint +
                           "'); LEMAN joints only turn, so that part of the motion is left out");
  // Limits: +-180 degrees, or the range the motion needs.
  for (size_t j = 0; j < sk.joints.size(); ++j)
    for (size_t d = 0; d < sk.joints[j].dofs.size(); ++d) {
      double lo = -180, hi = 180;
      for (const KeyPosture& k : out.animation.keys) {
        const auto it = k.joints.find(sk.joints[j].name);
        if (it == k.joints.end()) continue;
        lo = std::min(lo, std::floor(it->second[d]) - 1);
        hi = std::max(hi, std::ceil(it->second[d]) + 1);
      }
      sk.joints[j].dofs[d].min_deg = std::max(lo, -kWideLimit);
      sk.joints[j].dofs[d].max_deg = std::min(hi, kWideLimit);
    }
}

}  // namespace

int SkinWeights::dominant(long v) const {
  int best = joint[size_t(start[size_t(v)])];
  double bw = -1;
  for (int k = start[size_t(v)]; k < start[size_t(v) + 1]; ++k)
    if (weight[size_t(k)] > bw) {
      bw = weight[size_t(k)];
      best = joint[size_t(k)];
    }
  return best;
}

double SkinWeights::of(long v, int j) const {
  for (int k = start[size_t(v)]; k < start[size_t(v) + 1]; ++k)
    if (joint[size_t(k)] == j) return weight[size_t(k)];
  return 0;
}

ModelRig rig_from_model(const ModelFile& f, const ModelRigOptions& opt) {
  check(opt.scale > 0 && std::isfinite(opt.scale), "the scale must be a positive number of metres per unit");
  check(!f.nodes.empty(), "the model has no nodes");
  check(opt.animation < int(f.animations.size()), "no such animation");
  ModelRig out;
  const Tree tree = make_tree(f);
  std::vector<Mat4> bind;
  std::vector<char> is_bone;
  const bool mesh_node_in_bind = choose_bind(f, tree, bind, is_bone);
  const std::vector<char> joint = joint_nodes(f, is_bone);
  complete_bind(f, tree, is_bone, joint, bind);
  const bool any_bone = std::find(is_bone.begin(), is_bone.end(), 1) != is_bone.end();
  out.placement = !any_bone ? "node transforms (no bones)"
                  : mesh_node_in_bind ? "offset matrices, meshes in their nodes' frames"
                                      : "offset matrices, meshes as stored";
  const Joints J = make_skeleton(f, joint, bind, opt.scale, out.skeleton, out.warnings);
  weld_meshes(f, tree, bind, mesh_node_in_bind, J, opt.scale, out);
  if (!any_bone) out.warnings.push_back("the file has no bones: the skeleton is a single root joint");
  if (opt.animation >= 0 && any_bone) key_animation(f, J, bind, opt, out);
  out.skeleton.validate();
  return out;
}

std::vector<ModelAnimationInfo> model_animations(const ModelFile& f) {
  std::vector<ModelAnimationInfo> out;
  for (const ModelAnimation& a : f.animations) {
    ModelAnimationInfo i;
    i.name = a.name;
    i.seconds = a.duration / (a.ticks_per_second > 0 ? a.ticks_per_second : 25.0);
    i.channels = int(a.channels.size());
    for (const ModelChannel& c : a.channels)
      i.keys = std::max({i.keys, int(c.position.size()), int(c.rotation.size()), int(c.scaling.size())});
    out.push_back(i);
  }
  return out;
}

int find_model_animation(const ModelFile& f, const std::string& which) {
  for (size_t i = 0; i < f.animations.size(); ++i)
    if (f.animations[i].name == which) return int(i);
  if (!which.empty() && which.size() < 10 && std::all_of(which.begin(), which.end(), [](unsigned char c) { return std::isdigit(c) != 0; })) {
    const int i = std::stoi(which);
    if (i < int(f.animations.size())) return i;
  }
  std::string list;
  for (size_t i = 0; i < f.animations.size(); ++i)
    list += (i ? ", " : "") + std::to_string(i) + " '" + f.animations[i].name + "'";
  throw Error("--animation " + which + ": no such animation (the file has " +
              (list.empty() ? std::string("none") : list) + ")");
}

}  // namespace leman::model
