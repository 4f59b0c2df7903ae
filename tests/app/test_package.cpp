// Installing and packaging: `cmake --install` into a scratch prefix and the .deb from `cpack -G
// DEB`, each run from where it landed, on the sample characters it carries. Neither builds: they
// package the binary the test suite was built with.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "core/files.h"
#include "run_process.h"

using namespace leman;
namespace fs = std::filesystem;

namespace {

const std::string kSource = LEMAN_SOURCE_DIR;
const std::string kBuild = LEMAN_BUILD_DIR;

// The names of the files under `dir`, relative to it.
std::set<std::string> files_under(const std::string& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out.insert(fs::relative(e.path(), dir).string());
  return out;
}

// What an installed tree under `share` must hold: every sample character, the docs and the README.
void expect_shared_files(const std::string& share) {
  SCOPED_TRACE(share);
  EXPECT_EQ(files_under(share + "/characters"), files_under(kSource + "/data/characters"));
  EXPECT_EQ(files_under(share + "/docs"), files_under(kSource + "/docs"));
  for (const char* f : {"README.md", "LICENSE"})
    EXPECT_EQ(read_file(share + "/" + f), read_file(kSource + "/" + f)) << f;
}

// `leman info` with no scene, from `bin`: the sample character of the tree it was installed in.
void expect_info_finds_its_samples(const std::string& bin, const std::string& share) {
  const auto r = test::run_shell(bin + "/leman info");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("the sample character " + share + "/characters/arm.json (samples in " +
                       share + "/characters: arm.json, arm_flex.json, cmu_01_01.json, gummy.json)"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("scene      arm\njoints     4 (7 DOFs)"), std::string::npos) << r.out;
  // A sample named by its installed path.
  const auto g =
      test::run_shell(bin + "/leman info " + share + "/characters/gummy.json --json 2>/dev/null");
  ASSERT_EQ(g.code, 0) << g.out;
  const auto j = nlohmann::json::parse(g.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << g.out;
  EXPECT_EQ(j["name"], "gummy");
  EXPECT_GT(j["skin"]["vertices"].get<long>(), 100);
}

}  // namespace

TEST(Package, InstallPutsTheBinarySamplesAndDocsWhereTheBinaryFindsThem) {
  const std::string prefix = test::fresh_folder("leman_package_", "install");
  const auto r = test::run_shell("cmake --install " + kBuild + " --prefix " + prefix);
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_TRUE(fs::exists(prefix + "/bin/leman"));
  expect_shared_files(prefix + "/share/leman");
  const auto v = test::run_shell(prefix + "/bin/leman --version");
  EXPECT_EQ(v.code, 0) << v.out;
  EXPECT_EQ(v.out, std::string("leman ") + LEMAN_VERSION + "\n");
  expect_info_finds_its_samples(prefix + "/bin", prefix + "/share/leman");
}

TEST(Package, DebNamesItsDependenciesAndRunsWhereItIsUnpacked) {
  const std::string d = test::fresh_folder("leman_package_", "deb");
  const auto c = test::run_shell("cd " + kBuild + " && cpack -G DEB -B " + d + "/out");
  ASSERT_EQ(c.code, 0) << c.out;
  const std::string deb = d + "/out/leman_" + LEMAN_VERSION + "_amd64.deb";
  ASSERT_TRUE(fs::exists(deb)) << c.out;
  auto field = [&](const std::string& name) {
    const auto f = test::run_shell("dpkg-deb -f " + deb + " " + name);
    EXPECT_EQ(f.code, 0) << f.out;
    return f.out;
  };
  EXPECT_EQ(field("Package"), "leman\n");
  EXPECT_EQ(field("Version"), std::string(LEMAN_VERSION) + "\n");
  EXPECT_EQ(field("Architecture"), "amd64\n");
  // dpkg-shlibdeps named the Debian 12 libraries the binary links.
  const std::string depends = field("Depends");
  for (const char* lib : {"libopenvdb10.0", "libtbb12", "libembree3-3", "libassimp5", "libglfw3",
                          "libmetis5", "libstdc++6", "libc6"})
    EXPECT_NE(depends.find(lib), std::string::npos) << lib << " missing in " << depends;
  EXPECT_NE(field("Recommends").find("libegl-mesa0"), std::string::npos);
  // Unpacked into a scratch root: the same files as `cmake --install` under /usr, and it runs.
  const std::string root = d + "/root";
  const auto x = test::run_shell("dpkg -x " + deb + " " + root);
  ASSERT_EQ(x.code, 0) << x.out;
  ASSERT_TRUE(fs::exists(root + "/usr/bin/leman"));
  expect_shared_files(root + "/usr/share/leman");
  const auto v = test::run_shell(root + "/usr/bin/leman --version");
  EXPECT_EQ(v.code, 0) << v.out;
  EXPECT_EQ(v.out, std::string("leman ") + LEMAN_VERSION + "\n");
  expect_info_finds_its_samples(root + "/usr/bin", root + "/usr/share/leman");
}
