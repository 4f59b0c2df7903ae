#include "document/scene_io.h"

#include <gtest/gtest.h>

#include <set>

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/files.h"

using namespace leman;
using namespace leman::model;
using json = nlohmann::json;

namespace {

const std::string kArm = std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json";

json arm_json() { return json::parse(read_file(kArm)); }

// The error message for a mutated arm scene, or "" if it loaded.
std::string load_error(const std::function<void(json&)>& mutate) {
  json j = arm_json();
  mutate(j);
  try {
    parse_scene(j.dump(2), "test.json", "");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

void expect_error(const std::function<void(json&)>& mutate, const std::string& path,
                  const std::string& words) {
  const std::string msg = load_error(mutate);
  ASSERT_FALSE(msg.empty()) << "expected an error at " << path;
  EXPECT_EQ(msg.rfind("test.json: ", 0), 0u) << msg;
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  EXPECT_NE(msg.find(words), std::string::npos) << msg;
}

}  // namespace

TEST(SceneIo, LoadsTheDefaultCharacter) {
  const Scene s = load_scene(kArm);
  EXPECT_EQ(s.name, "arm");
  EXPECT_EQ(s.skeleton.joints.size(), 4u);
  EXPECT_GE(s.muscles.size(), 4u);
  EXPECT_GE(s.animation.duration(), 2.0);
  EXPECT_EQ(s.skeleton.joints[s.skeleton.find("elbow")].dofs.size(), 2u);
}

TEST(SceneIo, SaveLoadRoundTripsExactly) {
  const Scene s = load_scene(kArm);
  const std::string text = scene_to_json(s);
  const Scene back = parse_scene(text, "mem", s.directory);
  EXPECT_TRUE(back == s);
  EXPECT_EQ(scene_to_json(back), text);
  // Awkward doubles survive too.
  Scene t = s;
  t.muscles[0].position = Vec3(0.1 + 0.2, 1.0 / 3.0, -2.5e-7);
  t.simulation.friction = 0.1 + 0.7;
  const Scene t2 = parse_scene(scene_to_json(t), "mem", "");
  EXPECT_EQ(t2.muscles[0].position, t.muscles[0].position);
  EXPECT_EQ(t2.simulation.friction, t.simulation.friction);
}

TEST(SceneIo, BlobbyMusclesRoundTrip) {
  json j = arm_json();
  j["muscles"].push_back({{"name", "pec"}, {"kind", "blobby"}, {"link", "clavicle"},
                          {"threshold", 0.4},
                          {"keys", {{{"centre", {0, 0.01, 0}}, {"radius", 0.05}, {"weight", 1.2}},
                                    {{"centre", {0.02, 0, 0}}, {"radius", 0.04}}}}});
  const Scene s = parse_scene(j.dump(), "blob.json", "");
  const Muscle& m = s.muscles.back();
  ASSERT_EQ(m.kind, MuscleKind::blobby);
  ASSERT_EQ(m.blobby.keys.size(), 2u);
  EXPECT_EQ(m.blobby.keys[0].weight, 1.2);
  EXPECT_EQ(m.blobby.keys[1].weight, 1.0);  // default
  EXPECT_EQ(m.blobby.threshold, 0.4);
  const std::string text = scene_to_json(s);
  EXPECT_TRUE(parse_scene(text, "mem", "") == s);
  EXPECT_EQ(scene_to_json(parse_scene(text, "mem", "")), text);
}

TEST(SceneIo, SaveIsAtomicAndLoadable) {
  const std::string dir = "/tmp/leman_scene_io_test";
  std::filesystem::create_directories(dir);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  Scene s = load_scene(kArm);
  save_scene(dir + "/a.json", s);
  const std::string first = read_file(dir + "/a.json");
  s.simulation.friction = 0.25;
  save_scene(dir + "/a.json", s);
  // The new version under the name, the previous one as .bak, no temporary files.
  std::set<std::string> names;
  for (auto& e : std::filesystem::directory_iterator(dir)) names.insert(e.path().filename().string());
  EXPECT_EQ(names, (std::set<std::string>{"a.json", "a.json.bak"}));
  EXPECT_EQ(read_file(dir + "/a.json.bak"), first);
  EXPECT_TRUE(load_scene(dir + "/a.json") == s);
}

TEST(SceneIo, MalformedJsonNamesLineAndColumn) {
  try {
    parse_scene("{\n  \"leman_scene\": 1,\n  \"skeleton\": {,}\n}", "broken.json", "");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("broken.json:3:"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("malformed JSON"), std::string::npos) << e.what();
  }
}

TEST(SceneIo, EachBadInputGivesOneClearError) {
  expect_error([](json& j) { j.erase("skeleton"); }, "(top level)", "missing required key 'skeleton'");
  expect_error([](json& j) { j.erase("leman_scene"); }, "(top level)", "leman_scene");
  expect_error([](json& j) { j["leman_scene"] = 7; }, "leman_scene", "not supported");
  expect_error([](json& j) { j["colour"] = "red"; }, "colour", "unknown key");
  expect_error([](json& j) { j["muscles"][2]["axes"] = {0.1, -2, 0.3}; }, "muscles[2].axes",
               "3 semi-axes");
  expect_error([](json& j) { j["muscles"][1]["axes"] = "big"; }, "muscles[1].axes", "expected");
  expect_error([](json& j) { j["muscles"][0]["exponents"] = {1, 3.5}; }, "muscles[0].exponents[1]",
               "exponents");
  expect_error([](json& j) { j["muscles"][0]["exponents"] = {0.01, 1}; }, "muscles[0].exponents[0]",
               "exponents");
  expect_error([](json& j) { j["muscles"][3]["link"] = "knee"; }, "muscles[3].link", "'knee' does not exist");
  expect_error([](json& j) { j["muscles"][3]["name"] = "biceps"; }, "muscles[3].name", "used twice");
  expect_error([](json& j) { j["muscles"][0]["kind"] = "blob"; }, "muscles[0].kind", "\"blobby\"");
  expect_error([](json& j) { j["muscles"][0]["kind"] = "blobby"; }, "muscles[0].axes", "unknown key");
  auto blob = [](json& j) {
    j["muscles"][0] = {{"name", "pec"}, {"kind", "blobby"}, {"link", "clavicle"},
                       {"keys", {{{"centre", {0, 0, 0}}, {"radius", 0.05}}}}};
  };
  EXPECT_EQ(load_error(blob), "");
  expect_error([&](json& j) { blob(j); j["muscles"][0]["keys"] = json::array(); }, "muscles[0].keys", "at least one key");
  expect_error([&](json& j) { blob(j); j["muscles"][0]["keys"][0]["radius"] = -1; }, "muscles[0].keys[0].radius", "radius");
  expect_error([&](json& j) { blob(j); j["muscles"][0]["keys"][0]["weight"] = 0.4; }, "muscles[0]: no key", "would be empty");
  expect_error([&](json& j) { blob(j); j["muscles"][0]["threshold"] = 1.5; }, "muscles[0].threshold", "[0.001, 0.999]");
  expect_error([](json& j) { j["muscles"][0]["size"] = 1; }, "muscles[0].size", "unknown key");
  expect_error([](json& j) { j["skeleton"]["joints"][2]["parent"] = "hip"; },
               "skeleton.joints[2].parent", "'hip' does not exist");
  expect_error(
      [](json& j) {
        j["skeleton"]["joints"][1]["parent"] = "wrist";  // shoulder -> wrist -> elbow -> shoulder
      },
      "skeleton.joints", "cycle");
  expect_error([](json& j) { j["skeleton"]["joints"][1]["dofs"][0]["axis"] = "w"; },
               "skeleton.joints[1].dofs[0].axis", "\"x\", \"y\" or \"z\"");
  expect_error([](json& j) { j["skeleton"]["joints"][1]["dofs"][0]["min"] = 200; },
               "skeleton.joints[1].dofs[0]", "min is greater than max");
  expect_error([](json& j) { j["skeleton"]["joints"][1]["offset"] = {0, 0}; },
               "skeleton.joints[1].offset", "[x, y, z]");
  expect_error([](json& j) { j["fat"]["thickness"] = -0.01; }, "fat.thickness", "within [0, 0.5]");
  expect_error([](json& j) { j["implicit"]["voxel_size"] = 0; }, "implicit.voxel_size", "voxel size");
  expect_error([](json& j) { j["skin"]["edge_length"] = -1; }, "skin.edge_length", "edge length");
  expect_error([](json& j) { j["skin"]["source"] = "mesh"; }, "skin", "needs a \"mesh\" path");
  expect_error([](json& j) { j["simulation"]["substeps"] = 2.5; }, "simulation.substeps", "integer");
  expect_error([](json& j) { j["simulation"]["friction"] = 2; }, "simulation.friction", "[0, 1]");
  expect_error([](json& j) { j["simulation"]["gravity"] = {0, "down", 0}; }, "simulation.gravity", "m/s^2");
  expect_error([](json& j) { j["pins"][0]["joint"] = "toe"; }, "pins[0].joint", "'toe' does not exist");
  expect_error([](json& j) { j["pins"][0]["radius"] = -1; }, "pins[0].radius", "radius");
  expect_error([](json& j) { j["animation"]["keys"][1]["joints"]["elbow"] = {200, 0}; },
               "animation.keys[1].joints.elbow[0]", "limits [0, 150] degrees");
  expect_error([](json& j) { j["animation"]["keys"][1]["joints"]["elbow"] = {20}; },
               "animation.keys[1].joints.elbow", "2 DOF values");
  expect_error([](json& j) { j["animation"]["keys"][1]["joints"]["knee"] = {20}; },
               "animation.keys[1].joints.knee", "'knee' does not exist");
  expect_error([](json& j) { j["animation"]["keys"][2]["time"] = 0.5; }, "animation.keys[2].time",
               "later than the previous key");
  expect_error([](json& j) { j["animation"]["keys"][0]["tension"] = 3; }, "animation.keys[0].tension",
               "[-1, 1]");
}

TEST(SceneIo, MissingFileIsAClearError) {
  try {
    load_scene("/tmp/no_such_leman_scene.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/tmp/no_such_leman_scene.json"), std::string::npos);
  }
}

TEST(SceneIo, SetSectionValidatesLikeTheFile) {
  Scene s = load_scene(kArm);
  set_section(s, "simulation", R"({"friction": 0.4})", "cmd");
  EXPECT_EQ(s.simulation.friction, 0.4);
  const Scene before = s;
  EXPECT_THROW(set_section(s, "simulation", R"({"friction": 4})", "cmd"), Error);
  EXPECT_THROW(set_section(s, "simulation", R"({"frcition": 0.1})", "cmd"), Error);
  EXPECT_THROW(set_section(s, "nonsense", R"({})", "cmd"), Error);
  EXPECT_TRUE(s == before);
}

// A scene names files inside its own folder only.
TEST(SceneIo, SidecarPathsStayInsideTheSceneFolder) {
  expect_error([](json& j) { j["skin"] = {{"source", "mesh"}, {"mesh", "/etc/passwd"}}; }, "skin.mesh",
               "inside the scene's folder");
  expect_error([](json& j) { j["skin"] = {{"source", "mesh"}, {"mesh", "../../skin.obj"}}; }, "skin.mesh",
               "without '..'");
  expect_error([](json& j) { j["muscles"][0]["sculpt"] = "sub/../../x.vdb"; }, "muscles[0].sculpt",
               "inside the scene's folder");
}

TEST(SceneIo, AnAbsurdKeyCountIsRefused) {
  const std::string e = load_error([](json& j) {
    json keys = json::array();
    for (int i = 0; i < 100001; ++i) keys.push_back({{"time", 0.01 * i}});
    j["animation"]["keys"] = keys;
  });
  EXPECT_NE(e.find("animation.keys"), std::string::npos) << e.substr(0, 200);
  EXPECT_NE(e.find("at most 100000 keys"), std::string::npos) << e.substr(0, 200);
}
