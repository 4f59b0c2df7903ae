#include "formats/gltf.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/files.h"

namespace leman::model {
namespace {

using ojson = nlohmann::ordered_json;

constexpr int kByte = 5120, kShort = 5122, kUbyte = 5121, kUshort = 5123, kFloat = 5126, kUint = 5125;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;
constexpr double kShortMax = 32767;

// The binary buffer, its views and accessors.
class Builder {
 public:
  ojson views = ojson::array(), accessors = ojson::array();
  std::string bin;

  /// One accessor on a view of its own; `stride` 0 leaves the view tightly packed.
  int add(const void* data, size_t bytes, size_t count, int component, const char* type, int target,
          int stride = 0, bool normalized = false) {
    align();
    const size_t offset = bin.size();
    bin.append(static_cast<const char*>(data), bytes);
    ojson view = {{"buffer", 0}, {"byteOffset", offset}, {"byteLength", bytes}};
    if (stride) view["byteStride"] = stride;
    if (target) view["target"] = target;
    views.push_back(view);
    ojson acc = {{"bufferView", int(views.size()) - 1}, {"componentType", component}};
    if (normalized) acc["normalized"] = true;
    acc["count"] = count;
    acc["type"] = type;
    accessors.push_back(acc);
    return int(accessors.size()) - 1;
  }

  int floats(const std::vector<float>& data, int components, const char* type, int target,
             bool min_max) {
    const int a = add(data.data(), data.size() * sizeof(float), data.size() / size_t(components),
                      kFloat, type, target);
    if (min_max) set_min_max(a, data, components);
    return a;
  }

  // glTF wants min and max of the stored values (for integers, the integers themselves).
  template <class T>
  void set_min_max(int a, const std::vector<T>& data, int components, int stride_items = 0) {
    const size_t step = size_t(stride_items ? stride_items : components);
    std::vector<T> lo(static_cast<size_t>(components)), hi(lo);
    for (size_t i = 0; i + size_t(components) <= data.size(); i += step)
      for (size_t c = 0; c < size_t(components); ++c) {
        lo[c] = i == 0 ? data[i + c] : std::min(lo[c], data[i + c]);
        hi[c] = i == 0 ? data[i + c] : std::max(hi[c], data[i + c]);
      }
    accessors[size_t(a)]["min"] = lo;
    accessors[size_t(a)]["max"] = hi;
  }

  // Triangle indices, 16-bit when every index fits below the primitive-restart value 65535.
  int indices(const Triangles& f) {
    const bool small = f.size() == 0 || f.maxCoeff() < 65535;
    std::vector<uint32_t> wide;
    std::vector<uint16_t> narrow;
    for (long t = 0; t < f.rows(); ++t)
      for (int k = 0; k < 3; ++k) {
        if (small) narrow.push_back(uint16_t(f(t, k)));
        else wide.push_back(uint32_t(f(t, k)));
      }
    return small ? add(narrow.data(), narrow.size() * 2, narrow.size(), kUshort, "SCALAR", kElementArrayBuffer)
                 : add(wide.data(), wide.size() * 4, wide.size(), kUint, "SCALAR", kElementArrayBuffer);
  }

  void align() {
    while (bin.size() % 4) bin.push_back('\0');
  }
};

std::vector<float> as_floats(const Positions& p) {
  std::vector<float> out(size_t(p.rows()) * 3);
  for (long i = 0; i < p.rows(); ++i)
    for (int k = 0; k < 3; ++k) out[size_t(i) * 3 + size_t(k)] = float(p(i, k));
  return out;
}

// Unit normals as floats (a degenerate vertex gets +y, so every normal is unit length).
Positions safe_normals(const Positions& v, const Triangles& f) {
  Positions n = mesh::vertex_normals(v, f);
  for (long i = 0; i < n.rows(); ++i) {
    const double len = n.row(i).norm();
    if (!(len > 0.5)) n.row(i) << 0, 1, 0;
    else n.row(i) /= len;
  }
  return n;
}

ojson material(const std::string& name, double r, double g, double b, double a) {
  ojson m = {{"name", name},
             {"pbrMetallicRoughness", {{"baseColorFactor", {r, g, b, a}}, {"metallicFactor", 0.0}, {"roughnessFactor", 0.6}}}};
  if (a < 1) m["alphaMode"] = "BLEND";
  m["doubleSided"] = false;
  return m;
}

ojson trs(const Iso3& t) {
  const Eigen::Quaterniond q(t.linear());
  return {{"translation", {t.translation().x(), t.translation().y(), t.translation().z()}},
          {"rotation", {q.x(), q.y(), q.z(), q.w()}}};
}

void put_u32(std::string& s, uint32_t v) { s.append(reinterpret_cast<const char*>(&v), 4); }

// A frame carried into bind space: each vertex (and normal) moved back by its bone's motion from
// frame 0 to this frame, M_j = J_k,j * J_0,j^-1, so that glTF skinning (J_k,j * IBM_j with
// IBM_j = J_0,j^-1) takes it to the baked position again.
void to_bind_space(const Positions& x, const Positions* n, const VecXi& bone, const std::vector<Iso3>& jk,
                   const std::vector<Iso3>& j0, Positions& q, Positions* qn) {
  std::vector<Iso3> back(jk.size());
  for (size_t j = 0; j < jk.size(); ++j) back[j] = j0[j] * jk[j].inverse();
  q.resize(x.rows(), 3);
  if (qn) qn->resize(x.rows(), 3);
  for (long i = 0; i < x.rows(); ++i) {
    const int j = bone[i];
    const Vec3 p = x.row(i).transpose();
    q.row(i) = (j < 0 ? p : Vec3(back[size_t(j)] * p)).transpose();
    if (qn) {
      const Vec3 m = n->row(i).transpose();
      qn->row(i) = (j < 0 ? m : Vec3(back[size_t(j)].linear() * m)).transpose();
    }
  }
}

// One morph target's position offsets as normalized shorts in [-s, s] (s its largest component,
// carried by the target's weight), padded to 8 bytes a vertex for 4-byte alignment. Returns the
// accessor; `scale` is s and `error` the largest distance between decoded and given offsets.
int quantised_offsets(Builder& b, const Positions& d, float& scale, double& error) {
  scale = float(d.cwiseAbs().maxCoeff());
  std::vector<int16_t> q(size_t(d.rows()) * 4, 0);
  error = 0;
  for (long i = 0; i < d.rows(); ++i) {
    Vec3 decoded;
    for (int k = 0; k < 3; ++k) {
      const double c = scale > 0 ? std::round(d(i, k) / double(scale) * kShortMax) : 0;
      q[size_t(i) * 4 + size_t(k)] = int16_t(std::clamp(c, -kShortMax, kShortMax));
      decoded[k] = double(float(q[size_t(i) * 4 + size_t(k)] / kShortMax) * scale);
    }
    error = std::max(error, (decoded - d.row(i).transpose()).norm());
  }
  const int a = b.add(q.data(), q.size() * 2, size_t(d.rows()), kShort, "VEC3", kArrayBuffer, 8, true);
  b.set_min_max(a, q, 3, 4);
  return a;
}

// JOINTS_0 and WEIGHTS_0: every vertex on its one bone with weight 1 (unsigned byte 255).
void bind_attributes(Builder& b, const VecXi& bone, size_t nj, ojson& attributes) {
  const size_t nv = size_t(bone.size());
  if (nj <= 256) {
    std::vector<uint8_t> joints(nv * 4, 0);
    for (size_t i = 0; i < nv; ++i) joints[i * 4] = uint8_t(bone[long(i)]);
    attributes["JOINTS_0"] = b.add(joints.data(), joints.size(), nv, kUbyte, "VEC4", kArrayBuffer);
  } else {
    std::vector<uint16_t> joints(nv * 4, 0);
    for (size_t i = 0; i < nv; ++i) joints[i * 4] = uint16_t(bone[long(i)]);
    attributes["JOINTS_0"] = b.add(joints.data(), joints.size() * 2, nv, kUshort, "VEC4", kArrayBuffer);
  }
  std::vector<uint8_t> weights(nv * 4, 0);
  for (size_t i = 0; i < nv; ++i) weights[i * 4] = 255;
  attributes["WEIGHTS_0"] = b.add(weights.data(), weights.size(), nv, kUbyte, "VEC4", kArrayBuffer, 0, true);
}

std::string target_name(size_t frame) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%04zu", frame);
  return name;
}

// The skin mesh: the base shape (frame 0), bound to the skeleton, and a morph target per later
// frame. `weight` receives each target's weight at its own frame (1, or its quantisation range).
ojson skin_mesh(Builder& b, const Rig& rig, const BakedFrames& fr, const VecXi& bone, size_t nj,
                const GlbOptions& opt, std::vector<float>& weight, GlbReport& report) {
  const Triangles& tris = rig.skin.mesh.triangles;
  const size_t nf = fr.skin.size();
  const Positions n0 = safe_normals(fr.skin[0], tris);
  ojson attributes = {{"POSITION", b.floats(as_floats(fr.skin[0]), 3, "VEC3", kArrayBuffer, true)},
                      {"NORMAL", b.floats(as_floats(n0), 3, "VEC3", kArrayBuffer, false)}};
  if (nj > 0) bind_attributes(b, bone, nj, attributes);
  ojson prim = {{"attributes", attributes}, {"indices", b.indices(tris)}, {"material", 0}, {"mode", 4}};
  ojson targets = ojson::array(), names = ojson::array();
  weight.assign(nf > 0 ? nf - 1 : 0, 1.0f);
  for (size_t f = 1; f < nf; ++f) {
    const Positions nf_world = safe_normals(fr.skin[f], tris);
    Positions q, qn;
    to_bind_space(fr.skin[f], opt.compress ? nullptr : &nf_world, bone, fr.joints[f], fr.joints[0], q,
                  opt.compress ? nullptr : &qn);
    const Positions d = q - fr.skin[0];
    if (opt.compress) {
      double error = 0;
      targets.push_back({{"POSITION", quantised_offsets(b, d, weight[f - 1], error)}});
      report.max_quantisation_error = std::max(report.max_quantisation_error, error);
    } else {
      targets.push_back({{"POSITION", b.floats(as_floats(d), 3, "VEC3", kArrayBuffer, true)},
                         {"NORMAL", b.floats(as_floats(qn - n0), 3, "VEC3", kArrayBuffer, false)}});
    }
    names.push_back(target_name(f));
  }
  ojson mesh = {{"name", "skin"}};
  if (nf > 1) {
    prim["targets"] = targets;
    mesh["weights"] = std::vector<float>(nf - 1, 0.0f);
    mesh["extras"] = {{"targetNames", names}};
  }
  mesh["primitives"] = ojson::array({prim});
  return mesh;
}

// The glTF skin: joint j is node 1 + j; its inverse bind matrix is frame 0's J_0,j^-1.
ojson skeleton_skin(Builder& b, const Skeleton& sk, const std::vector<Iso3>& j0) {
  std::vector<float> ibm;
  ojson joints = ojson::array(), roots = ojson::array();
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    const Mat4 m = j0[j].inverse().matrix();
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) ibm.push_back(float(m(r, c)));  // column-major
    joints.push_back(int(1 + j));
    if (sk.joints[j].parent < 0) roots.push_back(int(1 + j));
  }
  ojson skin = {{"name", "skeleton"},
                {"inverseBindMatrices", b.floats(ibm, 16, "MAT4", 0, false)}};
  if (roots.size() == 1) skin["skeleton"] = roots[0];
  skin["joints"] = joints;
  return skin;
}

// A muscle's positions and normals quantised (KHR_mesh_quantization): positions as normalized
// shorts over their box, u = (p - centre) / half, so the node places them with
// T(centre) * S(half); normals of the u-space surface, S n normalised, as normalized bytes.
// Both padded to 4-byte elements. Returns the attributes; `centre` and `half` receive the box.
ojson quantised_mesh(Builder& b, const Positions& v, const Positions& n, Vec3& centre, Vec3& half) {
  const Vec3 lo = v.colwise().minCoeff().transpose(), hi = v.colwise().maxCoeff().transpose();
  centre = 0.5 * (lo + hi);
  half = 0.5 * (hi - lo);
  for (int k = 0; k < 3; ++k)
    if (!(half[k] > 0)) half[k] = 1;
  std::vector<int16_t> q(size_t(v.rows()) * 4, 0);
  std::vector<int8_t> qn(size_t(v.rows()) * 4, 0);
  for (long i = 0; i < v.rows(); ++i) {
    const Vec3 u = (v.row(i).transpose() - centre).cwiseQuotient(half);
    const Vec3 m = n.row(i).transpose().cwiseProduct(half).normalized();
    for (int k = 0; k < 3; ++k) {
      q[size_t(i) * 4 + size_t(k)] = int16_t(std::clamp(std::round(u[k] * kShortMax), -kShortMax, kShortMax));
      qn[size_t(i) * 4 + size_t(k)] = int8_t(std::clamp(std::round(m[k] * 127.0), -127.0, 127.0));
    }
  }
  const int pos = b.add(q.data(), q.size() * 2, size_t(v.rows()), kShort, "VEC3", kArrayBuffer, 8, true);
  b.set_min_max(pos, q, 3, 4);
  const int nrm = b.add(qn.data(), qn.size(), size_t(v.rows()), kByte, "VEC3", kArrayBuffer, 4, true);
  return {{"POSITION", pos}, {"NORMAL", nrm}};
}

// Muscles: polygonised in their own frame, children of their link's node.
void muscle_nodes(Builder& b, const Scene& scene, const Rig& rig, const GlbOptions& opt, ojson& nodes,
                  ojson& meshes) {
  for (size_t m = 0; m < rig.muscle_sets.size(); ++m) {
    Positions v;
    Triangles f;
    rig.muscle_sets[m].polygonise(v, f);
    if (f.rows() == 0) continue;
    const Positions nm = safe_normals(v, f);
    Iso3 place = rig.muscle_local[m];
    Vec3 centre = Vec3::Zero(), half = Vec3::Ones();
    const ojson attributes = opt.compress ? quantised_mesh(b, v, nm, centre, half)
                                          : ojson{{"POSITION", b.floats(as_floats(v), 3, "VEC3", kArrayBuffer, true)},
                                                  {"NORMAL", b.floats(as_floats(nm), 3, "VEC3", kArrayBuffer, false)}};
    meshes.push_back({{"name", scene.muscles[m].name},
                      {"primitives", ojson::array({{{"attributes", attributes},
                                                    {"indices", b.indices(f)},
                                                    {"material", 1},
                                                    {"mode", 4}}})}});
    ojson node = {{"name", "muscle " + scene.muscles[m].name}, {"mesh", int(meshes.size()) - 1}};
    place.translate(centre);
    node.update(trs(place));
    if (opt.compress) node["scale"] = {half.x(), half.y(), half.z()};
    nodes.push_back(node);
    auto& parent = nodes[1 + size_t(rig.muscle_link[m])];
    if (!parent.contains("children")) parent["children"] = ojson::array();
    parent["children"].push_back(int(nodes.size()) - 1);
  }
}

// The animation: the skin's weights (target f-1 at `weight` at frame f, 0 at the others) and
// every joint's rotation and translation, per frame.
ojson animation(Builder& b, const Skeleton& sk, const BakedFrames& fr, const std::vector<float>& weight) {
  const size_t nf = fr.skin.size(), nj = sk.joints.size();
  auto local = [&](const std::vector<Iso3>& world, size_t j) {
    const int p = sk.joints[j].parent;
    return p < 0 ? world[j] : Iso3(world[size_t(p)].inverse() * world[j]);
  };
  std::vector<float> times(nf);
  for (size_t f = 0; f < nf; ++f) times[f] = float(fr.times[f]);
  const int input = b.floats(times, 1, "SCALAR", 0, true);
  ojson samplers = ojson::array(), channels = ojson::array();
  if (nf > 1) {
    std::vector<float> w(nf * (nf - 1), 0.0f);
    for (size_t f = 1; f < nf; ++f) w[f * (nf - 1) + (f - 1)] = weight[f - 1];
    samplers.push_back({{"input", input}, {"output", b.floats(w, 1, "SCALAR", 0, false)}, {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", 0}, {"target", {{"node", 0}, {"path", "weights"}}}});
  }
  for (size_t j = 0; j < nj; ++j) {
    std::vector<float> rot, tr;
    Eigen::Quaterniond prev(1, 0, 0, 0);
    for (size_t f = 0; f < nf; ++f) {
      const Iso3 l = local(fr.joints[f], j);
      Eigen::Quaterniond q(l.linear());
      q.normalize();
      if (f > 0 && q.dot(prev) < 0) q.coeffs() = -q.coeffs();  // shortest path between samples
      prev = q;
      // Normalised in float so the validator sees unit quaternions.
      float c[4] = {float(q.x()), float(q.y()), float(q.z()), float(q.w())};
      const float len = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + c[3] * c[3]);
      for (float& x : c) rot.push_back(x / len);
      for (int k = 0; k < 3; ++k) tr.push_back(float(l.translation()[k]));
    }
    samplers.push_back({{"input", input}, {"output", b.floats(rot, 4, "VEC4", 0, false)}, {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", int(samplers.size()) - 1}, {"target", {{"node", int(1 + j)}, {"path", "rotation"}}}});
    samplers.push_back({{"input", input}, {"output", b.floats(tr, 3, "VEC3", 0, false)}, {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", int(samplers.size()) - 1}, {"target", {{"node", int(1 + j)}, {"path", "translation"}}}});
  }
  return {{"name", "bake"}, {"samplers", samplers}, {"channels", channels}};
}

std::string glb_container(const ojson& doc, const std::string& bin) {
  std::string js = doc.dump();
  while (js.size() % 4) js.push_back(' ');
  check(12 + 8 + js.size() + 8 + bin.size() < (uint64_t(1) << 32), "glb: the bake is larger than 4 GiB");
  std::string out;
  out.reserve(28 + js.size() + bin.size());
  out += "glTF";
  put_u32(out, 2);
  put_u32(out, uint32_t(12 + 8 + js.size() + 8 + bin.size()));
  put_u32(out, uint32_t(js.size()));
  out += "JSON";
  out += js;
  put_u32(out, uint32_t(bin.size()));
  out.append("BIN\0", 4);
  out += bin;
  return out;
}

}  // namespace

VecXi glb_vertex_bones(const Rig& rig, size_t joint_count) {
  const SkinRest& s = rig.skin;
  const long nv = s.mesh.vertices.rows();
  VecXi bone = VecXi::Constant(nv, -1);
  if (joint_count == 0) return bone;
  for (long i = 0; i < nv; ++i) {
    const int pin = i < s.pin_link.size() ? s.pin_link[i] : -1;
    const int anchor = i < s.anchor_link.size() ? s.anchor_link[i] : -1;
    bone[i] = pin >= 0 ? pin : anchor;
    check(bone[i] >= 0 && size_t(bone[i]) < joint_count,
          "glb: skin vertex " + std::to_string(i) + " is tied to joint " + std::to_string(bone[i]) +
              ", not one of the skeleton's " + std::to_string(joint_count));
  }
  return bone;
}

std::string glb_bytes(const Scene& scene, const Rig& rig, const BakedFrames& fr, const GlbOptions& opt,
                      GlbReport* report) {
  const size_t nf = fr.skin.size();
  const Skeleton& sk = scene.skeleton;
  const size_t nj = sk.joints.size();
  check(nf > 0, "glb: the bake has no frames");
  check(fr.times.size() == nf && fr.joints.size() == nf, "glb: frames, times and joints disagree");
  const long nv = rig.skin.mesh.vertices.rows();
  for (const auto& x : fr.skin) check(x.rows() == nv && x.allFinite(), "glb: a frame has the wrong size or non-finite positions");
  for (const auto& j : fr.joints) check(j.size() == nj, "glb: a frame's joint count is not the skeleton's");
  for (size_t f = 1; f < nf; ++f) check(fr.times[f] > fr.times[f - 1], "glb: frame times must increase");

  Builder b;
  GlbReport rep;
  const VecXi bone = glb_vertex_bones(rig, nj);
  std::vector<float> weight;
  ojson meshes = ojson::array({skin_mesh(b, rig, fr, bone, nj, opt, weight, rep)});
  ojson skin_node = {{"name", "skin"}, {"mesh", 0}};
  if (nj > 0) skin_node["skin"] = 0;
  ojson nodes = ojson::array({skin_node});
  // Skeleton: node 1 + j is joint j, with its rest local transform.
  const std::vector<Iso3> rest = sk.forward(sk.rest_pose());
  std::vector<std::vector<int>> children(nj);
  for (size_t j = 0; j < nj; ++j)
    if (sk.joints[j].parent >= 0) children[size_t(sk.joints[j].parent)].push_back(int(1 + j));
  for (size_t j = 0; j < nj; ++j) {
    const int p = sk.joints[j].parent;
    ojson node = {{"name", sk.joints[j].name}};
    node.update(trs(p < 0 ? rest[j] : Iso3(rest[size_t(p)].inverse() * rest[j])));
    if (!children[j].empty()) node["children"] = children[j];
    nodes.push_back(node);
  }
  muscle_nodes(b, scene, rig, opt, nodes, meshes);
  const ojson anim = animation(b, sk, fr, weight);

  ojson roots = ojson::array({0});
  for (size_t j = 0; j < nj; ++j)
    if (sk.joints[j].parent < 0) roots.push_back(int(1 + j));
  ojson doc;
  doc["asset"] = {{"version", "2.0"}, {"generator", "LEMAN"}};
  if (opt.compress) {
    doc["extensionsUsed"] = {"KHR_mesh_quantization"};
    doc["extensionsRequired"] = {"KHR_mesh_quantization"};
  }
  doc["scene"] = 0;
  doc["scenes"] = ojson::array({{{"name", scene.name.empty() ? "LEMAN" : scene.name}, {"nodes", roots}}});
  doc["nodes"] = nodes;
  doc["meshes"] = meshes;
  if (nj > 0) doc["skins"] = ojson::array({skeleton_skin(b, sk, fr.joints[0])});
  doc["materials"] = ojson::array({material("skin", 0.93, 0.72, 0.62, 1.0), material("muscle", 0.75, 0.22, 0.2, 1.0)});
  doc["animations"] = ojson::array({anim});
  b.align();
  doc["buffers"] = ojson::array({{{"byteLength", b.bin.size()}}});
  doc["bufferViews"] = b.views;
  doc["accessors"] = b.accessors;
  if (report) *report = rep;
  return glb_container(doc, b.bin);
}

void write_glb(const std::string& path, const Scene& scene, const Rig& rig, const BakedFrames& frames,
               const GlbOptions& options, GlbReport* report) {
  write_file_atomic(path, glb_bytes(scene, rig, frames, options, report));
}

std::string pc2_bytes(const BakedFrames& fr) {
  check(!fr.skin.empty(), "pc2: the bake has no frames");
  const long n = fr.skin[0].rows();
  std::string out("POINTCACHE2\0", 12);
  const int32_t version = 1, points = int32_t(n), samples = int32_t(fr.skin.size());
  const float start = float(fr.times.empty() ? 0.0 : fr.times[0] * fr.fps), rate = 1.0f;
  out.append(reinterpret_cast<const char*>(&version), 4);
  out.append(reinterpret_cast<const char*>(&points), 4);
  out.append(reinterpret_cast<const char*>(&start), 4);
  out.append(reinterpret_cast<const char*>(&rate), 4);  // one sample per frame
  out.append(reinterpret_cast<const char*>(&samples), 4);
  for (const auto& x : fr.skin) {
    check(x.rows() == n, "pc2: frames differ in vertex count");
    const std::vector<float> f = as_floats(x);
    out.append(reinterpret_cast<const char*>(f.data()), f.size() * 4);
  }
  return out;
}

void write_pc2(const std::string& path, const BakedFrames& frames) { write_file_atomic(path, pc2_bytes(frames)); }

std::vector<Positions> read_pc2(const std::string& path, double* sample_rate, double* start_frame) {
  const std::string b = read_file(path);
  check(b.size() >= 32 && std::memcmp(b.data(), "POINTCACHE2\0", 12) == 0, path + ": not a POINTCACHE2 file");
  int32_t version, points, samples;
  float start, rate;
  std::memcpy(&version, b.data() + 12, 4);
  std::memcpy(&points, b.data() + 16, 4);
  std::memcpy(&start, b.data() + 20, 4);
  std::memcpy(&rate, b.data() + 24, 4);
  std::memcpy(&samples, b.data() + 28, 4);
  check(version == 1, path + ": unsupported version " + std::to_string(version));
  check(points >= 0 && samples >= 0 && double(points) * samples * 12 + 32 == double(b.size()),
        path + ": the header promises " + std::to_string(points) + " points x " + std::to_string(samples) +
            " samples but the file holds " + std::to_string(b.size()) + " bytes");
  if (sample_rate) *sample_rate = rate;
  if (start_frame) *start_frame = start;
  std::vector<Positions> out(size_t(samples), Positions(points, 3));
  size_t off = 32;
  for (auto& x : out)
    for (long i = 0; i < points; ++i)
      for (int k = 0; k < 3; ++k, off += 4) {
        float v;
        std::memcpy(&v, b.data() + off, 4);
        x(i, k) = v;
      }
  return out;
}

}  // namespace leman::model
