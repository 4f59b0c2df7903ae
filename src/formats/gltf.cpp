#include "formats/gltf.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/files.h"

namespace leman::model {
namespace {

using ojson = nlohmann::ordered_json;

constexpr int kFloat = 5126, kUint = 5125;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;

// The binary buffer, its views and accessors.
class Builder {
 public:
  ojson views = ojson::array(), accessors = ojson::array();
  std::string bin;

  int floats(const std::vector<float>& data, int components, const char* type, int target,
             bool min_max) {
    align();
    const size_t offset = bin.size();
    bin.append(reinterpret_cast<const char*>(data.data()), data.size() * sizeof(float));
    ojson view = {{"buffer", 0}, {"byteOffset", offset}, {"byteLength", data.size() * sizeof(float)}};
    if (target) view["target"] = target;
    views.push_back(view);
    ojson acc = {{"bufferView", int(views.size()) - 1}, {"componentType", kFloat},
                 {"count", data.size() / size_t(components)}, {"type", type}};
    if (min_max) {
      std::vector<float> lo(size_t(components), INFINITY), hi(size_t(components), -INFINITY);
      for (size_t i = 0; i < data.size(); ++i) {
        lo[i % size_t(components)] = std::min(lo[i % size_t(components)], data[i]);
        hi[i % size_t(components)] = std::max(hi[i % size_t(components)], data[i]);
      }
      acc["min"] = lo;
      acc["max"] = hi;
    }
    accessors.push_back(acc);
    return int(accessors.size()) - 1;
  }

  int indices(const Triangles& f) {
    align();
    const size_t offset = bin.size();
    for (long t = 0; t < f.rows(); ++t)
      for (int k = 0; k < 3; ++k) {
        const uint32_t i = uint32_t(f(t, k));
        bin.append(reinterpret_cast<const char*>(&i), 4);
      }
    views.push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", size_t(f.rows()) * 12},
                     {"target", kElementArrayBuffer}});
    accessors.push_back({{"bufferView", int(views.size()) - 1}, {"componentType", kUint},
                         {"count", size_t(f.rows()) * 3}, {"type", "SCALAR"}});
    return int(accessors.size()) - 1;
  }

 private:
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

void put_u32(std::string& s, uint32_t v) { s.append(reinterpret_cast<const char*>(&v), 4); }

}  // namespace

std::string glb_bytes(const Scene& scene, const Rig& rig, const BakedFrames& fr) {
  const size_t nf = fr.skin.size();
  check(nf > 0, "glb: the bake has no frames");
  check(fr.times.size() == nf && fr.joints.size() == nf, "glb: frames, times and joints disagree");
  const Triangles& tris = rig.skin.mesh.triangles;
  const long nv = rig.skin.mesh.vertices.rows();
  for (const auto& x : fr.skin) check(x.rows() == nv && x.allFinite(), "glb: a frame has the wrong size or non-finite positions");
  for (size_t f = 1; f < nf; ++f) check(fr.times[f] > fr.times[f - 1], "glb: frame times must increase");
  const Skeleton& sk = scene.skeleton;
  const size_t nj = sk.joints.size();

  Builder b;
  ojson nodes = ojson::array(), meshes = ojson::array();
  ojson materials = ojson::array({material("skin", 0.93, 0.72, 0.62, 1.0), material("muscle", 0.75, 0.22, 0.2, 1.0)});

  // Skin: frame 0 is the base, frame k > 0 target k - 1.
  const Positions n0 = safe_normals(fr.skin[0], tris);
  ojson prim = {{"attributes", {{"POSITION", b.floats(as_floats(fr.skin[0]), 3, "VEC3", kArrayBuffer, true)},
                                {"NORMAL", b.floats(as_floats(n0), 3, "VEC3", kArrayBuffer, false)}}},
                {"indices", b.indices(tris)},
                {"material", 0},
                {"mode", 4}};
  if (nf > 1) {
    ojson targets = ojson::array();
    for (size_t f = 1; f < nf; ++f) {
      const Positions dp = fr.skin[f] - fr.skin[0];
      const Positions dn = safe_normals(fr.skin[f], tris) - n0;
      targets.push_back({{"POSITION", b.floats(as_floats(dp), 3, "VEC3", kArrayBuffer, true)},
                         {"NORMAL", b.floats(as_floats(dn), 3, "VEC3", kArrayBuffer, false)}});
    }
    prim["targets"] = targets;
  }
  ojson skin_mesh = {{"name", "skin"}, {"primitives", ojson::array({prim})}};
  if (nf > 1) skin_mesh["weights"] = std::vector<float>(nf - 1, 0.0f);
  meshes.push_back(skin_mesh);
  nodes.push_back({{"name", "skin"}, {"mesh", 0}});

  // Skeleton: node 1 + j is joint j, with its rest local transform.
  const std::vector<Iso3> rest = sk.forward(sk.rest_pose());
  auto local = [&](const std::vector<Iso3>& world, size_t j) {
    const int p = sk.joints[j].parent;
    return p < 0 ? world[j] : Iso3(world[size_t(p)].inverse() * world[j]);
  };
  std::vector<std::vector<int>> children(nj);
  for (size_t j = 0; j < nj; ++j)
    if (sk.joints[j].parent >= 0) children[size_t(sk.joints[j].parent)].push_back(int(1 + j));
  for (size_t j = 0; j < nj; ++j) {
    const Iso3 l = local(rest, j);
    const Eigen::Quaterniond q(l.linear());
    ojson node = {{"name", sk.joints[j].name},
                  {"translation", {l.translation().x(), l.translation().y(), l.translation().z()}},
                  {"rotation", {q.x(), q.y(), q.z(), q.w()}}};
    if (!children[j].empty()) node["children"] = children[j];
    nodes.push_back(node);
  }
  // Muscles: polygonised in their own frame, children of their link's node.
  for (size_t m = 0; m < rig.muscle_sets.size(); ++m) {
    Positions v;
    Triangles f;
    rig.muscle_sets[m].polygonise(v, f);
    if (f.rows() == 0) continue;
    const Positions nm = safe_normals(v, f);
    meshes.push_back({{"name", scene.muscles[m].name},
                      {"primitives", ojson::array({{{"attributes",
                                                     {{"POSITION", b.floats(as_floats(v), 3, "VEC3", kArrayBuffer, true)},
                                                      {"NORMAL", b.floats(as_floats(nm), 3, "VEC3", kArrayBuffer, false)}}},
                                                    {"indices", b.indices(f)},
                                                    {"material", 1},
                                                    {"mode", 4}}})}});
    const Iso3& lm = rig.muscle_local[m];
    const Eigen::Quaterniond q(lm.linear());
    nodes.push_back({{"name", "muscle " + scene.muscles[m].name},
                     {"mesh", int(meshes.size()) - 1},
                     {"translation", {lm.translation().x(), lm.translation().y(), lm.translation().z()}},
                     {"rotation", {q.x(), q.y(), q.z(), q.w()}}});
    const size_t link = size_t(rig.muscle_link[m]);
    auto& parent = nodes[1 + link];
    if (!parent.contains("children")) parent["children"] = ojson::array();
    parent["children"].push_back(int(nodes.size()) - 1);
  }

  // Animation: the skin's weights and every joint's rotation and translation, per frame.
  std::vector<float> times(nf);
  for (size_t f = 0; f < nf; ++f) times[f] = float(fr.times[f]);
  const int input = b.floats(times, 1, "SCALAR", 0, true);
  ojson samplers = ojson::array(), channels = ojson::array();
  if (nf > 1) {
    std::vector<float> w(nf * (nf - 1), 0.0f);
    for (size_t f = 1; f < nf; ++f) w[f * (nf - 1) + (f - 1)] = 1.0f;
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

  ojson roots = ojson::array({0});
  for (size_t j = 0; j < nj; ++j)
    if (sk.joints[j].parent < 0) roots.push_back(int(1 + j));
  while (b.bin.size() % 4) b.bin.push_back('\0');
  ojson doc;
  doc["asset"] = {{"version", "2.0"}, {"generator", "LEMAN"}};
  doc["scene"] = 0;
  doc["scenes"] = ojson::array({{{"name", scene.name.empty() ? "LEMAN" : scene.name}, {"nodes", roots}}});
  doc["nodes"] = nodes;
  doc["meshes"] = meshes;
  doc["materials"] = materials;
  doc["animations"] = ojson::array({{{"name", "bake"}, {"samplers", samplers}, {"channels", channels}}});
  doc["buffers"] = ojson::array({{{"byteLength", b.bin.size()}}});
  doc["bufferViews"] = b.views;
  doc["accessors"] = b.accessors;
  std::string js = doc.dump();
  while (js.size() % 4) js.push_back(' ');
  check(12 + 8 + js.size() + 8 + b.bin.size() < (uint64_t(1) << 32), "glb: the bake is larger than 4 GiB");
  std::string out;
  out.reserve(28 + js.size() + b.bin.size());
  out += "glTF";
  put_u32(out, 2);
  put_u32(out, uint32_t(12 + 8 + js.size() + 8 + b.bin.size()));
  put_u32(out, uint32_t(js.size()));
  out += "JSON";
  out += js;
  put_u32(out, uint32_t(b.bin.size()));
  out.append("BIN\0", 4);
  out += b.bin;
  return out;
}

void write_glb(const std::string& path, const Scene& scene, const Rig& rig, const BakedFrames& frames) {
  write_file_atomic(path, glb_bytes(scene, rig, frames));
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
