// libFuzzer target: .vdb sculpt sidecars as a scene reads them. The scene records the digest of
// the sidecar it was saved with, and a file that does not match is refused before OpenVDB reads
// it (OpenVDB trusts the sizes inside a file; see docs/reliability.md). The input is the sidecar.
#include "core/files.h"
#include "fuzz_input.h"
#include "implicit/sculpt.h"
#include "document/scene_io.h"

namespace {

struct Fixture {
  std::string dir, sidecar, scene_text;
  Fixture() {
    using namespace leman;
    dir = fuzz::scratch_path(".d");
    ::mkdir(dir.c_str(), 0755);
    sidecar = dir + "/arm.sculpt.vdb";
    // The arm with its deltoid sculpted, saved: a scene naming its sidecar and the digest.
    model::Scene s = model::load_scene(LEMAN_SOURCE_DIR "/data/characters/arm.json");
    implicit::LevelSetOptions o;
    o.voxel_size = 0.01;
    o.exterior_width = 0.03;
    Box3 b;
    b.extend(Vec3(-0.06, -0.06, -0.06));
    b.extend(Vec3(0.06, 0.06, 0.06));
    s.muscles[0].sculpted = std::make_shared<const implicit::LevelSet>(
        implicit::LevelSet::from_field([](const Vec3& p) { return p.norm() - 0.04; }, b, o));
    model::save_scene(dir + "/arm.json", s);
    scene_text = read_file(dir + "/arm.json");
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  static const Fixture f;
  fuzz::write_scratch(f.sidecar, data, size);
  fuzz::expect_clean([&] { model::parse_scene(f.scene_text, f.dir + "/arm.json", f.dir); });
  return 0;
}
