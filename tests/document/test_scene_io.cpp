#include "document/scene_io.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstring>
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
  expect_error([](json& j) { j["simulation"]["strain_limit"] = 0.9; }, "simulation.strain_limit", "[1.05, 10]");
  expect_error([](json& j) { j["simulation"]["strain_limit"] = 11; }, "simulation.strain_limit", "[1.05, 10]");
  expect_error([](json& j) { j["simulation"]["strain_limit"] = "tight"; }, "simulation.strain_limit", "");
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

namespace {

// The arm with its first muscle sculpted into a 4 cm ball (1 cm voxels): a scene with a sidecar.
Scene sculpted_arm() {
  Scene s = load_scene(kArm);
  implicit::LevelSetOptions o;
  o.voxel_size = 0.01;
  o.exterior_width = 0.03;
  Box3 b;
  b.extend(Vec3(-0.06, -0.06, -0.06));
  b.extend(Vec3(0.06, 0.06, 0.06));
  s.muscles[0].sculpted = std::make_shared<const implicit::LevelSet>(
      implicit::LevelSet::from_field([](const Vec3& p) { return p.norm() - 0.04; }, b, o));
  return s;
}

std::string fresh_dir(const std::string& name) {
  const std::string d = "/tmp/leman_test_scene_" + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

size_t entries(const std::string& d) {
  size_t n = 0;
  for (const auto& e : std::filesystem::directory_iterator(d)) (void)e, ++n;
  return n;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

// A chain of 30 000 joints, listed leaf first: resolved and ordered in linear time (it took 80 s),
// in the order passes over the file give (each joint after its parent).
TEST(SceneIo, ALongChainListedLeafFirstLoadsInOrder) {
  json j = arm_json();
  json joints = json::array();
  const int n = 30000;
  for (int i = n - 1; i >= 0; --i)
    joints.push_back({{"name", "j" + std::to_string(i)}, {"parent", i ? json("j" + std::to_string(i - 1)) : json(nullptr)},
                      {"offset", {0, 0.001, 0}}, {"dofs", {{{"axis", "z"}}}}});
  j["skeleton"]["joints"] = joints;
  j["muscles"] = json::array();
  j["pins"] = json::array();
  j["animation"] = {{"keys", json::array()}};
  j.erase("pose");
  const Scene s = parse_scene(j.dump(), "chain.json", "");
  ASSERT_EQ(s.skeleton.joints.size(), size_t(n));
  for (int i = 0; i < n; ++i) {
    ASSERT_EQ(s.skeleton.joints[size_t(i)].name, "j" + std::to_string(i));
    ASSERT_EQ(s.skeleton.joints[size_t(i)].parent, i - 1);
  }
  const Scene back = parse_scene(scene_to_json(s), "chain.json (saved)", "");
  EXPECT_TRUE(back == s);
  // A cycle is still found, and named.
  j["skeleton"]["joints"][5]["parent"] = "j29994";  // j29994 hangs from itself, and the joints below it
  const std::string e = error_of([&] { parse_scene(j.dump(), "chain.json", ""); });
  EXPECT_NE(e.find("forms a cycle"), std::string::npos) << e;
}

TEST(SceneIo, DeepNestingAnywhereIsRefusedWithItsPlace) {
  json j = arm_json();
  std::string text = j.dump();
  text.insert(text.rfind('}'), ", \"name\": " + std::string(100000, '[') + std::string(100000, ']'));
  const std::string e = error_of([&] { parse_scene(text, "deep.json", ""); });
  EXPECT_NE(e.find("deep.json:1:"), std::string::npos) << e.substr(0, 300);
  EXPECT_NE(e.find("nested more than 64 levels deep"), std::string::npos) << e.substr(0, 300);
}

// A sidecar or a skin mesh that is a link out of the scene's folder is refused before it is read,
// so its content is never quoted.
TEST(SceneIo, FilesThatLeadOutOfTheSceneFolderAreRefusedUnread) {
  const std::string d = fresh_dir("links");
  std::filesystem::create_directories(d + "/outside");
  std::filesystem::create_directories(d + "/scene");
  write_file_atomic(d + "/outside/secret.txt", "root:x:0:0:secret-content\n");
  ASSERT_EQ(::symlink((d + "/outside/secret.txt").c_str(), (d + "/scene/skin.obj").c_str()), 0);
  ASSERT_EQ(::symlink((d + "/outside/secret.txt").c_str(), (d + "/scene/arm.sculpt.vdb").c_str()), 0);
  json j = arm_json();
  j["muscles"][0]["sculpt"] = "arm.sculpt.vdb";
  const std::string e = error_of([&] { parse_scene(j.dump(), d + "/scene/arm.json", d + "/scene"); });
  EXPECT_NE(e.find("muscles[0].sculpt: " + d + "/scene/arm.sculpt.vdb: leads outside the scene's folder"),
            std::string::npos) << e;
  EXPECT_EQ(e.find("secret-content"), std::string::npos);
  std::filesystem::remove_all(d);
}

// A damaged sidecar (one saved without a digest, as an older LEMAN's scene would be) is refused
// naming the scene, the muscle's sculpt and the sidecar (tests/implicit/test_vdb_files.cpp has
// what is checked inside it: non-finite values, spread voxels, transforms).
TEST(SceneIo, ABadSidecarIsRefusedNamingTheSceneAndTheMuscle) {
  const std::string d = fresh_dir("bad_sidecar");
  const Scene s = sculpted_arm();
  save_scene(d + "/arm.json", s);
  std::string bytes = read_file(d + "/arm.sculpt.vdb");
  bytes.resize(bytes.size() / 2);
  write_file_atomic(d + "/arm.sculpt.vdb", bytes);
  json j = json::parse(read_file(d + "/arm.json"));
  j["muscles"][0].erase("sculpt_digest");
  const std::string e = error_of([&] { parse_scene(j.dump(), d + "/arm.json", d); });
  EXPECT_NE(e.find(d + "/arm.json: muscles[0].sculpt: " + d + "/arm.sculpt.vdb: not a readable .vdb file"),
            std::string::npos) << e;
  std::filesystem::remove_all(d);
}

// A save that cannot happen leaves nothing behind: no sidecar, no .skin.ply, no 0-byte .bak.
TEST(SceneIo, AFailedSaveLeavesNothingBehind) {
  const std::string d = fresh_dir("failed_save");
  std::filesystem::create_directories(d + "/arm.json");  // the target is a folder
  const Scene s = sculpted_arm();
  const std::string e = error_of([&] { save_scene(d + "/arm.json", s); });
  EXPECT_NE(e.find("arm.json: is a folder; refusing to write over it"), std::string::npos) << e;
  EXPECT_EQ(entries(d), 1u);
  EXPECT_EQ(entries(d + "/arm.json"), 0u);
  EXPECT_NE(error_of([&] { save_scene("", s); }).find("empty file name"), std::string::npos);
  std::filesystem::remove_all(d);
}

TEST(SceneIo, KeyListsPastTheMemoryBudgetAreRefusedBeforeTheyAreBuilt) {
  json j = arm_json();
  json keys = json::array();
  for (int i = 0; i < 20000; ++i)
    keys.push_back({{"time", 0.01 * i}, {"joints", {{"elbow", {10, 0}}, {"shoulder", {0, 0, 0}}}}});
  j["animation"]["keys"] = keys;
  const std::string text = j.dump();
  ::setenv("LEMAN_MEMORY_LIMIT", "48M", 1);
  const std::string e = error_of([&] { parse_scene(text, "keys.json", ""); });
  ::unsetenv("LEMAN_MEMORY_LIMIT");
  EXPECT_NE(e.find("keys.json"), std::string::npos) << e;
  EXPECT_NE(e.find("more than the memory budget"), std::string::npos) << e;
  EXPECT_NO_THROW(parse_scene(text, "keys.json", ""));
}

// What a save writes, removing it removes: the modeler's recovery file takes its sculpt sidecar
// and its backup with it, and leaves the scene it was recovering alone.
TEST(SceneIo, RemovingASavedSceneTakesItsSidecarsAndBackup) {
  const std::string d = fresh_dir("remove_saved");
  const Scene s = sculpted_arm();
  save_scene(d + "/arm.json", s);
  save_scene(d + "/arm.json.recovery.json", s);
  save_scene(d + "/arm.json.recovery.json", s);  // a second autosave: the first becomes its .bak
  ASSERT_TRUE(std::filesystem::exists(d + "/arm.json.recovery.sculpt.vdb"));
  ASSERT_TRUE(std::filesystem::exists(d + "/arm.json.recovery.json.bak"));
  remove_saved_scene(d + "/arm.json.recovery.json");
  std::set<std::string> left;
  for (const auto& e : std::filesystem::directory_iterator(d)) left.insert(e.path().filename().string());
  EXPECT_EQ(left, (std::set<std::string>{"arm.json", "arm.sculpt.vdb"}));
  EXPECT_NO_THROW(load_scene(d + "/arm.json"));
  remove_saved_scene(d + "/arm.json.recovery.json");  // again: nothing there, nothing thrown
  std::filesystem::remove_all(d);
}
