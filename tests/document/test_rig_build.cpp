// Building the rig: its errors name the scene's file and the muscle at fault.
#include "document/rig_build.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/files.h"
#include "document/scene_io.h"

using namespace leman;
using namespace leman::model;

TEST(RigBuild, ErrorsNameTheSceneFileAndTheMuscle) {
  const std::string d = "/tmp/leman_test_rig_build";
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  auto j = nlohmann::json::parse(read_file(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json"));
  j["implicit"]["voxel_size"] = 0.0001;  // the deltoid would need billions of voxels
  write_file_atomic(d + "/fine.json", j.dump());
  try {
    build_rig(load_scene(d + "/fine.json"));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(d + "/fine.json: muscles[0] 'deltoid': level set: a grid of", 0), 0u) << m;
    EXPECT_NE(m.find("increase the voxel size"), std::string::npos) << m;
  }
  std::filesystem::remove_all(d);
}
