#include "core/files.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <dirent.h>
#include <filesystem>

#include "core/error.h"

using namespace leman;

namespace {
std::string temp_dir() {
  char tmpl[] = "/tmp/leman_test_XXXXXX";
  return mkdtemp(tmpl);
}
int count_entries(const std::string& dir) {
  int n = 0;
  for (auto& e : std::filesystem::directory_iterator(dir)) (void)e, ++n;
  return n;
}
}  // namespace

TEST(Files, AtomicWriteCreatesAndReplacesWithoutLeftovers) {
  const std::string dir = temp_dir();
  const std::string path = dir + "/a.txt";
  write_file_atomic(path, "first");
  EXPECT_EQ(read_file(path), "first");
  write_file_atomic(path, std::string(100000, 'x'));
  EXPECT_EQ(read_file(path).size(), 100000u);
  EXPECT_EQ(count_entries(dir), 1);  // no temporary file left behind
}

TEST(Files, WriteIntoMissingFolderThrowsAndNamesPath) {
  try {
    write_file_atomic("/nonexistent_leman_dir/x.txt", "data");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent_leman_dir/x.txt"), std::string::npos);
  }
}

TEST(Files, ReadMissingFileThrowsWithPath) {
  try {
    read_file("/tmp/definitely_missing_leman_file.json");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("definitely_missing_leman_file.json"), std::string::npos);
  }
}

TEST(Files, PathHelpers) {
  EXPECT_EQ(parent_dir("data/characters/arm.json"), "data/characters");
  EXPECT_EQ(parent_dir("arm.json"), "");
  EXPECT_EQ(parent_dir("/arm.json"), "/");
  EXPECT_EQ(join_path("data", "skin.obj"), "data/skin.obj");
  EXPECT_EQ(join_path("data/", "skin.obj"), "data/skin.obj");
  EXPECT_EQ(join_path("data", "/abs/skin.obj"), "/abs/skin.obj");
  EXPECT_EQ(join_path("", "skin.obj"), "skin.obj");
}

TEST(Files, AssetsResolveInTheSceneFolderThenTheAssetPath) {
  namespace fs = std::filesystem;
  const std::string root = "/tmp/leman_test_assets";
  fs::remove_all(root);
  fs::create_directories(root + "/scene");
  fs::create_directories(root + "/lib/sub");
  write_file_atomic(root + "/lib/sub/shared.ply", "x");
  write_file_atomic(root + "/lib/both.ply", "lib");
  write_file_atomic(root + "/scene/both.ply", "scene");
  ::setenv("LEMAN_ASSET_PATH", ("/nowhere::" + root + "/lib").c_str(), 1);
  EXPECT_EQ(find_asset(root + "/scene", "sub/shared.ply"), root + "/lib/sub/shared.ply");
  EXPECT_EQ(find_asset(root + "/scene", "both.ply"), root + "/scene/both.ply");
  EXPECT_EQ(find_asset(root + "/scene", "missing.ply"), root + "/scene/missing.ply");
  EXPECT_EQ(find_asset(root + "/scene", "sub"), root + "/scene/sub");  // folders are not files
  ::unsetenv("LEMAN_ASSET_PATH");
  EXPECT_EQ(find_asset(root + "/scene", "sub/shared.ply"), root + "/scene/sub/shared.ply");
  fs::remove_all(root);
}

TEST(Files, AFileTooLargeToReadIsRefusedBeforeReading) {
  const std::string path = "/tmp/leman_test_huge.bin";
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::fclose(f);
  }
  ASSERT_EQ(::truncate(path.c_str(), off_t(kMaxReadBytes + 1)), 0);  // sparse: no disk used
  try {
    read_file(path);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("larger than the 4096 MiB"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}
