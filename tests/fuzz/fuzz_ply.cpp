// libFuzzer target: PLY meshes (mesh::parse_ply) and the skin-layer files built on them.
#include "fuzz_input.h"
#include "mesh/ply_io.h"
#include "document/scene_io.h"
#include "document/skin_layers.h"

namespace {
const leman::model::Skeleton& skeleton() {
  static const leman::model::Scene s = leman::model::load_scene(LEMAN_SOURCE_DIR "/data/characters/arm.json");
  return s.skeleton;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  fuzz::expect_clean([&] {
    const mesh::PlyMesh m = mesh::parse_ply(fuzz::text(data, size), "fuzz.ply");
    for (long f = 0; f < m.mesh.triangles.rows(); ++f)
      for (int k = 0; k < 3; ++k)
        fuzz::require(m.mesh.triangles(f, k) >= 0 && m.mesh.triangles(f, k) < m.mesh.vertices.rows(),
                      "a parsed face indexes a missing vertex");
  });
  const std::string path = fuzz::scratch_path(".skin.ply");
  fuzz::write_scratch(path, data, size);
  fuzz::expect_clean([&] { model::read_skin_layers(path, skeleton()); });
  return 0;
}
