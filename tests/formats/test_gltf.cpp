#include "formats/gltf.h"

#include <gtest/gtest.h>

#include <cstring>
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
    opt.frames = 5;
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
  // Target k holds frame k+1 minus frame 0: check one vertex through the binary chunk.
  const int t2 = doc["meshes"][0]["primitives"][0]["targets"][2]["POSITION"];
  const auto& view = doc["bufferViews"][doc["accessors"][size_t(t2)]["bufferView"].get<size_t>()];
  float d[3];
  std::memcpy(d, glb.data() + bin_at + 8 + view["byteOffset"].get<size_t>() + 12 * 100, 12);
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(d[k], b.frames.skin[3](100, k) - b.frames.skin[0](100, k), 1e-6);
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
