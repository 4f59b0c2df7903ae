#include "core/files.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <dirent.h>
#include <sys/stat.h>

#include <filesystem>
#include <functional>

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

namespace {
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}
}  // namespace

// Only regular files are read: a folder, a FIFO or a device is refused at once (a FIFO without
// a writer would block forever, /dev/zero would never end), whatever link leads to it.
TEST(Files, OnlyRegularFilesAreRead) {
  const std::string dir = temp_dir();
  ASSERT_EQ(::mkfifo((dir + "/fifo").c_str(), 0600), 0);
  ASSERT_EQ(::symlink("/dev/zero", (dir + "/zero.json").c_str()), 0);
  EXPECT_NE(error_of([&] { read_file(dir); }).find("is a folder, not a regular file"), std::string::npos);
  EXPECT_NE(error_of([&] { read_file(dir + "/fifo"); }).find("is a FIFO"), std::string::npos);
  EXPECT_NE(error_of([&] { read_file("/dev/zero"); }).find("is a character device"), std::string::npos);
  const std::string via_link = error_of([&] { read_file(dir + "/zero.json"); });
  EXPECT_NE(via_link.find(dir + "/zero.json: is a character device"), std::string::npos) << via_link;
  EXPECT_NE(error_of([&] { read_file(""); }).find("empty file name"), std::string::npos);
  // A link to a regular file the caller names is followed.
  write_file_atomic(dir + "/real.txt", "content");
  ASSERT_EQ(::symlink((dir + "/real.txt").c_str(), (dir + "/link.txt").c_str()), 0);
  EXPECT_EQ(read_file(dir + "/link.txt"), "content");
  std::filesystem::remove_all(dir);
}

TEST(Files, AFileLargerThanTheCallersLimitIsRefused) {
  const std::string dir = temp_dir();
  write_file_atomic(dir + "/a.json", std::string(3 << 20, ' '));
  EXPECT_NE(error_of([&] { read_file(dir + "/a.json", uint64_t(1) << 20); }).find("3 MiB is larger than the 1 MiB"),
            std::string::npos);
  ::setenv("LEMAN_MEMORY_LIMIT", "1M", 1);
  EXPECT_NE(error_of([&] { read_file(dir + "/a.json"); }).find("more than the memory budget"), std::string::npos);
  ::unsetenv("LEMAN_MEMORY_LIMIT");
  std::filesystem::remove_all(dir);
}

// A folder, a socket or a FIFO is never written over; an empty name writes nothing; a failed
// write leaves no temporary file and no backup behind.
TEST(Files, WritesRefuseWhatIsNotAFileAndLeaveNothingOnFailure) {
  const std::string dir = temp_dir();
  ASSERT_EQ(::mkfifo((dir + "/fifo").c_str(), 0600), 0);
  std::filesystem::create_directory(dir + "/sub");
  EXPECT_NE(error_of([&] { write_file_atomic(dir + "/sub", "x", true); }).find("is a folder; refusing"),
            std::string::npos);
  EXPECT_NE(error_of([&] { write_file_atomic(dir + "/fifo", "x"); }).find("is a FIFO"), std::string::npos);
  EXPECT_NE(error_of([&] { write_file_atomic("", "x"); }).find("empty file name"), std::string::npos);
  EXPECT_NE(error_of([&] { write_file_atomic(dir + "/", "x"); }).find("names a folder"), std::string::npos);
  EXPECT_EQ(count_entries(dir), 2);  // fifo and sub only: no .bak, no temporary
  EXPECT_EQ(count_entries(dir + "/sub"), 0);
  std::filesystem::remove_all(dir);
}

// A planted link at the target is replaced, never written through; temporaries get fresh names.
TEST(Files, ALinkAtTheTargetIsReplacedNotFollowed) {
  const std::string dir = temp_dir();
  write_file_atomic(dir + "/victim.txt", "precious");
  ASSERT_EQ(::symlink((dir + "/victim.txt").c_str(), (dir + "/out.txt").c_str()), 0);
  write_file_atomic(dir + "/out.txt", "new");
  EXPECT_EQ(read_file(dir + "/victim.txt"), "precious");
  EXPECT_EQ(read_file(dir + "/out.txt"), "new");
  EXPECT_FALSE(std::filesystem::is_symlink(dir + "/out.txt"));
  // An old-style predictable temporary name planted as a link does not redirect anything.
  ASSERT_EQ(::symlink((dir + "/victim.txt").c_str(), (dir + "/out.txt.tmp." + std::to_string(::getpid())).c_str()), 0);
  write_file_atomic(dir + "/out.txt", "newer", true);
  EXPECT_EQ(read_file(dir + "/victim.txt"), "precious");
  EXPECT_EQ(read_file(dir + "/out.txt.bak"), "new");
  std::filesystem::remove_all(dir);
}

TEST(Files, AFileSetCommitsInOrderOrLeavesNothing) {
  const std::string dir = temp_dir();
  write_file_atomic(dir + "/scene.json", "old scene");
  {
    FileSet files;
    files.add(dir + "/side.vdb", "side");
    files.add(dir + "/scene.json", "new scene", true);
    EXPECT_EQ(count_entries(dir), 3);  // the scene and two staged temporaries
    // Dropped without commit: nothing changes.
  }
  EXPECT_EQ(count_entries(dir), 1);
  EXPECT_EQ(read_file(dir + "/scene.json"), "old scene");
  {
    FileSet files;
    files.add(dir + "/side.vdb", "side");
    EXPECT_THROW(files.add(dir, "x"), Error);  // the second target is a folder
  }
  EXPECT_EQ(count_entries(dir), 1);  // the first one's temporary went too
  FileSet files;
  files.add(dir + "/side.vdb", "side");
  files.add(dir + "/scene.json", "new scene", true);
  files.commit();
  EXPECT_EQ(read_file(dir + "/side.vdb"), "side");
  EXPECT_EQ(read_file(dir + "/scene.json"), "new scene");
  EXPECT_EQ(read_file(dir + "/scene.json.bak"), "old scene");
  EXPECT_EQ(count_entries(dir), 3);
  std::filesystem::remove_all(dir);
}

// A file a scene names that leads out of its folder through a link is refused before it is read.
TEST(Files, AssetsThatLeadOutOfTheirFolderAreRefused) {
  const std::string dir = temp_dir();
  std::filesystem::create_directories(dir + "/scene/meshes");
  std::filesystem::create_directories(dir + "/outside");
  write_file_atomic(dir + "/outside/secret.obj", "secret");
  write_file_atomic(dir + "/scene/meshes/real.obj", "v");
  ASSERT_EQ(::symlink((dir + "/outside/secret.obj").c_str(), (dir + "/scene/skin.obj").c_str()), 0);
  ASSERT_EQ(::symlink((dir + "/outside").c_str(), (dir + "/scene/lib").c_str()), 0);
  ASSERT_EQ(::symlink("meshes/real.obj", (dir + "/scene/inside.obj").c_str()), 0);
  const std::string e = error_of([&] { find_asset(dir + "/scene", "skin.obj"); });
  EXPECT_NE(e.find("skin.obj: leads outside the scene's folder"), std::string::npos) << e;
  EXPECT_EQ(e.find("secret\""), std::string::npos);
  EXPECT_NE(error_of([&] { find_asset(dir + "/scene", "lib/secret.obj"); }).find("leads outside"), std::string::npos);
  EXPECT_EQ(find_asset(dir + "/scene", "inside.obj"), dir + "/scene/inside.obj");  // a link within is fine
  std::filesystem::remove_all(dir);
}

TEST(Files, SameFileComparesWhatPathsName) {
  const std::string dir = temp_dir();
  write_file_atomic(dir + "/a", "x");
  ASSERT_EQ(::symlink((dir + "/a").c_str(), (dir + "/b").c_str()), 0);
  EXPECT_TRUE(same_file(dir + "/a", dir + "/b"));
  EXPECT_TRUE(same_file(dir + "/a", dir + "/./a"));
  EXPECT_FALSE(same_file(dir + "/a", dir + "/missing"));
  std::filesystem::remove_all(dir);
}
