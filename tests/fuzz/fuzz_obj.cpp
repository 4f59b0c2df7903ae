// libFuzzer target: OBJ meshes (mesh::parse_obj).
#include "fuzz_input.h"
#include "mesh/obj_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  leman::fuzz::expect_clean([&] {
    const leman::mesh::TriMesh m = leman::mesh::parse_obj(leman::fuzz::text(data, size), "fuzz.obj");
    for (long f = 0; f < m.triangles.rows(); ++f)
      for (int k = 0; k < 3; ++k)
        leman::fuzz::require(m.triangles(f, k) >= 0 && m.triangles(f, k) < m.vertices.rows(),
                             "a parsed face indexes a missing vertex");
  });
  return 0;
}
