#include "formats/gltf.h"

#include <gtest/gtest.h>

#include <cstring>
#include <functional>
#include <map>
#include <set>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "document/rig_build.h"
#include "core/files.h"
#include "document/bake.h"
#include "document/scene_io.h"

using namespace leman;
using namespace leman::model;

namespace {

const std::string kArm = std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json";

struct Baked {
  Scene scene;
  Rig rig;
  BakedFrames frames;
};

const Baked& arm_bake() {
  static const Baked b = [] {
    Baked out{load_scene(kArm), {}, {}};
    out.rig = build_rig(out.scene);
    BakeOptions opt;
    opt.fps = 4;  // six frames over 1.25 s: the elbow flexes and the forearm turns
    opt.frames = 6;
    opt.on_frame = [&](int, double t, const Positions& x) {
      out.frames.times.push_back(t);
      out.frames.skin.push_back(x);
      out.frames.joints.push_back(out.scene.skeleton.forward(evaluate(out.scene.skeleton, out.scene.animation, t, &out.scene.pose)));
    };
    bake(out.scene, out.rig, opt);
    return out;
  }();
  return b;
}

uint32_t u32(const std::string& b, size_t at) {
  uint32_t v;
  std::memcpy(&v, b.data() + at, 4);
  return v;
}

// A reader and evaluator of the .glb, written from the glTF 2.0 specification (not from the
// writer): accessors of any component type, node TRS with linearly sampled animation (slerp
// for rotations), skins (joint world matrix times inverse bind matrix, weighted) and morph
// targets with animated weights.
class GlbEval {
 public:
  nlohmann::json doc;

  explicit GlbEval(const std::string& glb) {
    const uint32_t json_len = u32(glb, 12);
    doc = nlohmann::json::parse(glb.substr(20, json_len));
    bin_ = glb.substr(20 + json_len + 8);
  }

  /// Accessor `a` as doubles, count x components, normalized integers mapped per the spec.
  std::vector<double> accessor(size_t a) const {
    const auto& acc = doc["accessors"][a];
    const auto& view = doc["bufferViews"][acc["bufferView"].get<size_t>()];
    const int ct = acc["componentType"];
    const size_t comp_size = ct == 5126 || ct == 5125 ? 4 : ct == 5122 || ct == 5123 ? 2 : 1;
    const std::map<std::string, size_t> n_of{{"SCALAR", 1}, {"VEC2", 2}, {"VEC3", 3}, {"VEC4", 4}, {"MAT4", 16}};
    const size_t nc = n_of.at(acc["type"]);
    const size_t stride = view.value("byteStride", nc * comp_size);
    const size_t start = view.value("byteOffset", size_t(0)) + acc.value("byteOffset", size_t(0));
    const bool normalized = acc.value("normalized", false);
    const size_t count = acc["count"];
    std::vector<double> out;
    for (size_t i = 0; i < count; ++i)
      for (size_t c = 0; c < nc; ++c) {
        const char* at = bin_.data() + start + i * stride + c * comp_size;
        EXPECT_LE(start + i * stride + (c + 1) * comp_size, view["byteOffset"].get<size_t>() + view["byteLength"].get<size_t>());
        double v = 0;
        if (ct == 5126) {
          float f;
          std::memcpy(&f, at, 4);
          v = f;
        } else if (ct == 5122) {
          int16_t x;
          std::memcpy(&x, at, 2);
          v = normalized ? std::max(x / 32767.0, -1.0) : x;
        } else if (ct == 5123) {
          uint16_t x;
          std::memcpy(&x, at, 2);
          v = normalized ? x / 65535.0 : x;
        } else if (ct == 5121) {
          v = normalized ? uint8_t(*at) / 255.0 : uint8_t(*at);
        } else if (ct == 5120) {
          v = normalized ? std::max(int8_t(*at) / 127.0, -1.0) : int8_t(*at);
        } else if (ct == 5125) {
          uint32_t x;
          std::memcpy(&x, at, 4);
          v = x;
        } else {
          ADD_FAILURE() << "component type " << ct;
        }
        out.push_back(v);
      }
    return out;
  }

  /// Every node's world matrix at time t (the "bake" animation sampled there).
  std::vector<Mat4> world(double t) const {
    const size_t n = doc["nodes"].size();
    std::vector<Vec3> tr(n, Vec3::Zero()), sc(n, Vec3::Ones());
    std::vector<Eigen::Quaterniond> rot(n, Eigen::Quaterniond::Identity());
    for (size_t i = 0; i < n; ++i) {
      const auto& nd = doc["nodes"][i];
      if (nd.contains("translation")) tr[i] = vec(nd["translation"], 0, 3);
      if (nd.contains("scale")) sc[i] = vec(nd["scale"], 0, 3);
      if (nd.contains("rotation")) {
        const auto q = vec(nd["rotation"], 0, 4);
        rot[i] = Eigen::Quaterniond(q[3], q[0], q[1], q[2]);
      }
    }
    for (const auto& ch : doc["animations"][0]["channels"]) {
      const size_t node = ch["target"]["node"];
      const std::string path = ch["target"]["path"];
      if (path == "weights") continue;
      const size_t nc = path == "rotation" ? 4 : 3;
      const auto v = sample(ch["sampler"], t, nc);
      if (path == "translation") tr[node] = vec(v, 0, 3);
      if (path == "scale") sc[node] = vec(v, 0, 3);
      if (path == "rotation") rot[node] = Eigen::Quaterniond(v[3], v[0], v[1], v[2]);
    }
    std::vector<int> parent(n, -1);
    for (size_t i = 0; i < n; ++i)
      for (const auto& c : doc["nodes"][i].value("children", nlohmann::json::array())) parent[c.get<size_t>()] = int(i);
    std::vector<Mat4> local(n), out(n);
    for (size_t i = 0; i < n; ++i) {
      Aff3 m = Aff3::Identity();
      m.translate(tr[i]).rotate(rot[i].normalized()).scale(sc[i]);
      local[i] = m.matrix();
    }
    std::function<Mat4(size_t)> w = [&](size_t i) -> Mat4 {
      return parent[i] < 0 ? local[i] : Mat4(w(size_t(parent[i])) * local[i]);
    };
    for (size_t i = 0; i < n; ++i) out[i] = w(i);
    return out;
  }

  /// Node 0's morph weights at time t.
  std::vector<double> weights(double t) const {
    const size_t nt = doc["meshes"][0]["weights"].size();
    for (const auto& ch : doc["animations"][0]["channels"])
      if (ch["target"]["path"] == "weights" && ch["target"]["node"] == 0) return sample(ch["sampler"], t, nt);
    return doc["meshes"][0]["weights"].get<std::vector<double>>();
  }

  /// The skin mesh (node 0) at time t: morphed, then skinned.
  Positions skin_at(double t) const {
    const auto& prim = doc["meshes"][0]["primitives"][0];
    const auto base = accessor(prim["attributes"]["POSITION"]);
    const long nv = long(base.size() / 3);
    std::vector<double> v = base;
    const auto w = weights(t);
    const auto targets = prim.value("targets", nlohmann::json::array());
    EXPECT_EQ(w.size(), targets.size());
    for (size_t k = 0; k < targets.size() && k < w.size(); ++k) {
      if (w[k] == 0) continue;
      const auto d = accessor(targets[k]["POSITION"]);
      for (size_t i = 0; i < v.size(); ++i) v[i] += w[k] * d[i];
    }
    Positions out(nv, 3);
    const auto& node = doc["nodes"][0];
    const std::vector<Mat4> wm = world(t);
    if (!node.contains("skin")) {
      for (long i = 0; i < nv; ++i) out.row(i) = (wm[0] * Eigen::Vector4d(v[3 * i], v[3 * i + 1], v[3 * i + 2], 1)).head<3>().transpose();
      return out;
    }
    const auto& skin = doc["skins"][node["skin"].get<size_t>()];
    const auto ibm = accessor(skin["inverseBindMatrices"]);
    std::vector<Mat4> joint_mat;
    for (size_t j = 0; j < skin["joints"].size(); ++j)
      joint_mat.push_back(wm[skin["joints"][j].get<size_t>()] * Eigen::Map<const Mat4>(ibm.data() + 16 * j));
    const auto joints = accessor(prim["attributes"]["JOINTS_0"]);
    const auto jw = accessor(prim["attributes"]["WEIGHTS_0"]);
    for (long i = 0; i < nv; ++i) {
      Mat4 m = Mat4::Zero();
      for (int c = 0; c < 4; ++c) m += jw[size_t(4 * i + c)] * joint_mat[size_t(joints[size_t(4 * i + c)])];
      out.row(i) = (m * Eigen::Vector4d(v[3 * i], v[3 * i + 1], v[3 * i + 2], 1)).head<3>().transpose();
    }
    return out;
  }

 private:
  std::string bin_;

  template <class V>
  static Eigen::VectorXd vec(const V& v, size_t from, size_t n) {
    Eigen::VectorXd out(n);
    for (size_t i = 0; i < n; ++i) out[long(i)] = v[from + i];
    return out;
  }

  // A LINEAR sampler's value at t (clamped at the ends; slerp for quaternions).
  std::vector<double> sample(size_t s, double t, size_t nc) const {
    const auto& smp = doc["animations"][0]["samplers"][s];
    EXPECT_EQ(smp["interpolation"], "LINEAR");
    const auto in = accessor(smp["input"]);
    const auto out = accessor(smp["output"]);
    size_t k = 0;
    while (k + 1 < in.size() && in[k + 1] <= t) ++k;
    const size_t k1 = std::min(k + 1, in.size() - 1);
    const double a = k1 == k ? 0 : std::clamp((t - in[k]) / (in[k1] - in[k]), 0.0, 1.0);
    std::vector<double> r(nc);
    if (nc == 4 && doc["animations"][0]["channels"].size() > 0) {
      bool rotation = false;
      for (const auto& ch : doc["animations"][0]["channels"])
        if (ch["sampler"] == s && ch["target"]["path"] == "rotation") rotation = true;
      if (rotation) {
        const Eigen::Quaterniond q0(out[4 * k + 3], out[4 * k], out[4 * k + 1], out[4 * k + 2]);
        const Eigen::Quaterniond q1(out[4 * k1 + 3], out[4 * k1], out[4 * k1 + 1], out[4 * k1 + 2]);
        const Eigen::Quaterniond q = q0.slerp(a, q1);
        return {q.x(), q.y(), q.z(), q.w()};
      }
    }
    for (size_t c = 0; c < nc; ++c) r[c] = (1 - a) * out[nc * k + c] + a * out[nc * k1 + c];
    return r;
  }
};

// Largest distance between the file's skin and the bake over every vertex of every frame.
double worst_frame_error(const GlbEval& g, const BakedFrames& fr) {
  double worst = 0;
  for (size_t f = 0; f < fr.skin.size(); ++f) {
    const Positions x = g.skin_at(fr.times[f]);
    EXPECT_EQ(x.rows(), fr.skin[f].rows());
    if (x.rows() != fr.skin[f].rows()) return INFINITY;
    worst = std::max(worst, (x - fr.skin[f]).rowwise().norm().maxCoeff());
  }
  return worst;
}

}  // namespace

TEST(Gltf, GlbHoldsTheSkinAnimationSkeletonAndMuscles) {
  const Baked& b = arm_bake();
  const std::string glb = glb_bytes(b.scene, b.rig, b.frames);
  ASSERT_GT(glb.size(), 28u);
  EXPECT_EQ(glb.substr(0, 4), "glTF");
  EXPECT_EQ(u32(glb, 4), 2u);
  EXPECT_EQ(u32(glb, 8), glb.size());
  const uint32_t json_len = u32(glb, 12);
  EXPECT_EQ(glb.substr(16, 4), "JSON");
  EXPECT_EQ(json_len % 4, 0u);
  const auto doc = nlohmann::json::parse(glb.substr(20, json_len));
  const size_t bin_at = 20 + json_len;
  EXPECT_EQ(glb.substr(bin_at + 4, 4), std::string("BIN\0", 4));
  EXPECT_EQ(u32(glb, bin_at), doc["buffers"][0]["byteLength"].get<uint32_t>());
  // One skin mesh with a morph target per frame after the first, one mesh per muscle.
  EXPECT_EQ(doc["meshes"].size(), 1 + b.scene.muscles.size());
  EXPECT_EQ(doc["meshes"][0]["primitives"][0]["targets"].size(), b.frames.skin.size() - 1);
  EXPECT_EQ(doc["nodes"].size(), 1 + b.scene.skeleton.joints.size() + b.scene.muscles.size());
  const auto& anim = doc["animations"][0];
  EXPECT_EQ(anim["channels"].size(), 1 + 2 * b.scene.skeleton.joints.size());
  // The base shape is frame 0: its POSITION bounds are the frame's bounds (as floats).
  const int pos = doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"];
  const auto& acc = doc["accessors"][size_t(pos)];
  EXPECT_EQ(acc["count"].get<long>(), b.rig.skin.mesh.vertices.rows());
  EXPECT_NEAR(acc["max"][1].get<double>(), b.frames.skin[0].col(1).maxCoeff(), 1e-6);
  // The skeleton is a glTF skin the skin mesh's node uses: a joint per skeleton joint, an inverse
  // bind matrix each, JOINTS_0 / WEIGHTS_0 on the primitive.
  ASSERT_EQ(doc["skins"].size(), 1u);
  EXPECT_EQ(doc["nodes"][0]["skin"], 0);
  EXPECT_EQ(doc["skins"][0]["joints"].size(), b.scene.skeleton.joints.size());
  EXPECT_EQ(doc["accessors"][doc["skins"][0]["inverseBindMatrices"].get<size_t>()]["count"],
            b.scene.skeleton.joints.size());
  EXPECT_TRUE(doc["meshes"][0]["primitives"][0]["attributes"].contains("JOINTS_0"));
  EXPECT_TRUE(doc["meshes"][0]["primitives"][0]["attributes"].contains("WEIGHTS_0"));
  // Targets are named by the frame they hold; float offsets and normals need no extension.
  const auto& names = doc["meshes"][0]["extras"]["targetNames"];
  ASSERT_EQ(names.size(), b.frames.skin.size() - 1);
  EXPECT_EQ(names[0], "frame_0001");
  EXPECT_EQ(names[4], "frame_0005");
  EXPECT_TRUE(doc["meshes"][0]["primitives"][0]["targets"][0].contains("NORMAL"));
  EXPECT_FALSE(doc.contains("extensionsRequired"));
}

// Each skin vertex follows one bone: the link it is pinned to, else the link its tissue anchor
// hangs on; the file's JOINTS_0 say the same with weight 1.
TEST(Gltf, EachSkinVertexIsBoundToItsAnchorsLink) {
  const Baked& b = arm_bake();
  const VecXi bone = glb_vertex_bones(b.rig, b.scene.skeleton.joints.size());
  ASSERT_EQ(bone.size(), b.rig.skin.mesh.vertices.rows());
  std::set<int> used;
  for (long i = 0; i < bone.size(); ++i) {
    const int expected = b.rig.skin.pin_link[i] >= 0 ? b.rig.skin.pin_link[i] : b.rig.skin.anchor_link[i];
    ASSERT_EQ(bone[i], expected) << "vertex " << i;
    used.insert(bone[i]);
  }
  EXPECT_GE(used.size(), 3u);  // upper arm, forearm, hand at least
  EXPECT_EQ(glb_vertex_bones(b.rig, 0), VecXi::Constant(bone.size(), -1));
  const GlbEval g(glb_bytes(b.scene, b.rig, b.frames));
  const auto& attr = g.doc["meshes"][0]["primitives"][0]["attributes"];
  const auto joints = g.accessor(attr["JOINTS_0"]), weights = g.accessor(attr["WEIGHTS_0"]);
  for (long i = 0; i < bone.size(); ++i) {
    ASSERT_EQ(joints[size_t(4 * i)], bone[i]) << "vertex " << i;
    EXPECT_EQ(weights[size_t(4 * i)], 1.0);
    EXPECT_EQ(weights[size_t(4 * i + 1)] + weights[size_t(4 * i + 2)] + weights[size_t(4 * i + 3)], 0.0);
  }
}

// What a client computes (animated joints times inverse bind matrices, applied to the morphed
// mesh) is the baked skin at every frame time, for every vertex; and the targets hold only what
// the bones do not explain.
TEST(Gltf, SkinnedMorphedMeshIsTheBakeAtEveryFrame) {
  const Baked& b = arm_bake();
  const GlbEval g(glb_bytes(b.scene, b.rig, b.frames));
  const double size = (b.frames.skin[0].colwise().maxCoeff() - b.frames.skin[0].colwise().minCoeff()).norm();
  const double worst = worst_frame_error(g, b.frames);
  EXPECT_LT(worst, 1e-5 * std::max(1.0, size)) << "largest error " << worst << " m";
  double moved = 0, offset = 0;
  const auto& targets = g.doc["meshes"][0]["primitives"][0]["targets"];
  for (size_t f = 1; f < b.frames.skin.size(); ++f) {
    moved = std::max(moved, (b.frames.skin[f] - b.frames.skin[0]).rowwise().norm().maxCoeff());
    const auto d = g.accessor(targets[f - 1]["POSITION"]);
    for (size_t i = 0; i < d.size(); i += 3) offset = std::max(offset, Vec3(d[i], d[i + 1], d[i + 2]).norm());
  }
  EXPECT_GT(moved, 0.05);             // the hand travels
  EXPECT_LT(offset, 0.5 * moved);     // the bones carry most of it
  // Between two frames the file blends them (weights in between, joints interpolated).
  const Positions mid = g.skin_at(0.5 * (b.frames.times[2] + b.frames.times[3]));
  EXPECT_TRUE(mid.allFinite());
  EXPECT_LT((mid - b.frames.skin[2]).rowwise().norm().maxCoeff(), moved);
}

// --compress: the position offsets are normalized shorts (KHR_mesh_quantization, required), no
// normal targets, and the skin still lands on the bake within the reported quantisation error.
TEST(Gltf, CompressedTargetsStayWithinTheReportedError) {
  const Baked& b = arm_bake();
  GlbOptions opt;
  opt.compress = true;
  GlbReport rep;
  const std::string glb = glb_bytes(b.scene, b.rig, b.frames, opt, &rep);
  const GlbEval g(glb);
  EXPECT_EQ(g.doc["extensionsUsed"], nlohmann::json::array({"KHR_mesh_quantization"}));
  EXPECT_EQ(g.doc["extensionsRequired"], nlohmann::json::array({"KHR_mesh_quantization"}));
  const auto& targets = g.doc["meshes"][0]["primitives"][0]["targets"];
  ASSERT_EQ(targets.size(), b.frames.skin.size() - 1);
  for (const auto& t : targets) {
    EXPECT_FALSE(t.contains("NORMAL"));
    const auto& acc = g.doc["accessors"][t["POSITION"].get<size_t>()];
    EXPECT_EQ(acc["componentType"], 5122);
    EXPECT_EQ(acc["normalized"], true);
    EXPECT_EQ(g.doc["bufferViews"][acc["bufferView"].get<size_t>()]["byteStride"], 8);
  }
  EXPECT_GT(rep.max_quantisation_error, 0.0);
  EXPECT_LT(rep.max_quantisation_error, 1e-5);  // 16 bits over each target's own range
  const double worst = worst_frame_error(g, b.frames);
  EXPECT_LT(worst, rep.max_quantisation_error + 1e-5) << "largest error " << worst << " m";
  // The muscles' quantised meshes land where the float ones do: node scale and translation undo
  // the quantisation; normals (transformed by the inverse transpose) keep their direction.
  const std::string plain = glb_bytes(b.scene, b.rig, b.frames);
  const GlbEval gp(plain);
  const double t = b.frames.times[3];
  const std::vector<Mat4> wc = g.world(t), wp = gp.world(t);
  size_t muscles = 0;
  for (size_t i = 0; i < g.doc["nodes"].size(); ++i) {
    const auto& node = g.doc["nodes"][i];
    if (!node.contains("mesh") || node["mesh"] == 0) continue;
    ++muscles;
    EXPECT_TRUE(node.contains("scale"));
    const auto& ac = g.doc["meshes"][node["mesh"].get<size_t>()]["primitives"][0]["attributes"];
    const auto& ap = gp.doc["meshes"][gp.doc["nodes"][i]["mesh"].get<size_t>()]["primitives"][0]["attributes"];
    const auto pc = g.accessor(ac["POSITION"]), pp = gp.accessor(ap["POSITION"]);
    const auto nc = g.accessor(ac["NORMAL"]), np = gp.accessor(ap["NORMAL"]);
    ASSERT_EQ(pc.size(), pp.size());
    const Mat3 nmc = wc[i].topLeftCorner<3, 3>().inverse().transpose(), nmp = wp[i].topLeftCorner<3, 3>().inverse().transpose();
    double worst_p = 0, worst_cos = 1;
    for (size_t k = 0; k < pc.size(); k += 3) {
      const Vec3 xc = (wc[i] * Eigen::Vector4d(pc[k], pc[k + 1], pc[k + 2], 1)).head<3>();
      const Vec3 xp = (wp[i] * Eigen::Vector4d(pp[k], pp[k + 1], pp[k + 2], 1)).head<3>();
      worst_p = std::max(worst_p, (xc - xp).norm());
      const Vec3 dc = (nmc * Vec3(nc[k], nc[k + 1], nc[k + 2])).normalized();
      const Vec3 dp = (nmp * Vec3(np[k], np[k + 1], np[k + 2])).normalized();
      worst_cos = std::min(worst_cos, dc.dot(dp));
    }
    EXPECT_LT(worst_p, 2e-5) << "muscle node " << i;
    EXPECT_GT(worst_cos, std::cos(2.0 * M_PI / 180)) << "muscle node " << i;
  }
  EXPECT_EQ(muscles, b.scene.muscles.size());
  const double per_frame = double(plain.size() - glb.size()) / double(targets.size());
  EXPECT_GE(per_frame, 16.0 * double(b.rig.skin.mesh.vertices.rows()));  // 24 -> 8 bytes a vertex
}

// The same on the imported CMU figure (38 joints in a deep hierarchy, a root that walks away),
// plain and compressed.
TEST(Gltf, WalkingFigureIsTheBakeAtEveryFrame) {
  Baked b{load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/cmu_01_01.json"), {}, {}};
  b.rig = build_rig(b.scene);
  BakeOptions opt;
  opt.fps = 2;  // four frames over 1.5 s of the walk
  opt.frames = 4;
  opt.on_frame = [&](int, double t, const Positions& x) {
    b.frames.times.push_back(t);
    b.frames.skin.push_back(x);
    b.frames.joints.push_back(b.scene.skeleton.forward(evaluate(b.scene.skeleton, b.scene.animation, t, &b.scene.pose)));
  };
  bake(b.scene, b.rig, opt);
  ASSERT_EQ(b.frames.skin.size(), 4u);
  EXPECT_GT((b.frames.joints[3][0].translation() - b.frames.joints[0][0].translation()).norm(), 0.1);  // it walks
  const double size = (b.frames.skin[0].colwise().maxCoeff() - b.frames.skin[0].colwise().minCoeff()).norm();
  const double plain = worst_frame_error(GlbEval(glb_bytes(b.scene, b.rig, b.frames)), b.frames);
  EXPECT_LT(plain, 1e-5 * std::max(1.0, size)) << "largest error " << plain << " m";
  GlbOptions small;
  small.compress = true;
  GlbReport rep;
  const double compressed = worst_frame_error(GlbEval(glb_bytes(b.scene, b.rig, b.frames, small, &rep)), b.frames);
  EXPECT_LT(compressed, rep.max_quantisation_error + 1e-5 * std::max(1.0, size)) << "largest error " << compressed << " m";
  EXPECT_LT(rep.max_quantisation_error, 1e-4);
}

TEST(Gltf, BadBakesAreRefused) {
  const Baked& b = arm_bake();
  BakedFrames empty;
  EXPECT_THROW(glb_bytes(b.scene, b.rig, empty), Error);
  BakedFrames wrong = b.frames;
  wrong.skin[1].conservativeResize(10, 3);
  EXPECT_THROW(glb_bytes(b.scene, b.rig, wrong), Error);
  BakedFrames backwards = b.frames;
  std::swap(backwards.times[0], backwards.times[1]);
  EXPECT_THROW(glb_bytes(b.scene, b.rig, backwards), Error);
}

TEST(Gltf, PointCacheRoundTrips) {
  const Baked& b = arm_bake();
  const std::string path = "/tmp/leman_test.pc2";
  write_pc2(path, b.frames);
  double rate = 0, start = -1;
  const auto back = read_pc2(path, &rate, &start);
  ASSERT_EQ(back.size(), b.frames.skin.size());
  EXPECT_EQ(rate, 1.0);
  EXPECT_EQ(start, 0.0);
  for (size_t f = 0; f < back.size(); ++f)
    EXPECT_EQ(back[f], b.frames.skin[f].cast<float>().cast<double>()) << "frame " << f;
  // A truncated cache is named as such.
  std::string bytes = pc2_bytes(b.frames);
  bytes.resize(bytes.size() - 12);
  write_file_atomic(path, bytes);
  try {
    read_pc2(path);
    ADD_FAILURE() << "a truncated cache was read";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("the header promises"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}
