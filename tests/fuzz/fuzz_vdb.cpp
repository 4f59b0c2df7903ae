// libFuzzer target: .vdb sculpt sidecars as a scene reads them, two ways (the first byte picks):
// - raw bytes: the scene records the digest of the sidecar it was saved with, and a file that
//   does not match is refused before OpenVDB reads it (OpenVDB trusts the sizes inside a file;
//   see docs/reliability.md);
// - a grid built from the bytes (voxel size, transform, class, background, then voxels: their
//   coordinates and values, NaN, infinities and far-apart voxels included), written as a valid
//   file whose digest the scene records: it reaches LEMAN's own checks of what a sidecar holds
//   (finite values, a plain voxel scale, voxels within reach, the block table's budget).
#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>

#include <cstring>
#include <sstream>

#include "core/files.h"
#include "document/scene_io.h"
#include "fuzz_input.h"
#include "implicit/sculpt.h"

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

// Reads little pieces of the input in order; zeros once it runs out.
struct Reader {
  const uint8_t* p;
  size_t n;
  template <class T>
  T get() {
    T v{};
    const size_t k = std::min(sizeof v, n);
    std::memcpy(&v, p, k);
    p += k;
    n -= k;
    return v;
  }
};

std::string grid_file(Reader in) {
  openvdb::initialize();
  const uint8_t shape = in.get<uint8_t>();
  const double dx = (shape & 3) == 0 ? 0.01 : (shape & 3) == 1 ? 0.002 : (shape & 3) == 2 ? 1e-4 : 0.5;
  auto g = openvdb::FloatGrid::create((shape & 4) ? in.get<float>() : 0.03f);
  auto xf = openvdb::math::Transform::createLinearTransform(dx);
  if (shape & 8) xf->postTranslate(openvdb::Vec3d(in.get<int8_t>(), 0, 0));
  if (shape & 16) xf->postRotate(0.5, openvdb::math::Y_AXIS);
  g->setTransform(xf);
  g->setGridClass((shape & 32) ? openvdb::GRID_FOG_VOLUME : openvdb::GRID_LEVEL_SET);
  g->setName((shape & 64) ? "biceps" : "deltoid");
  auto acc = g->getAccessor();
  for (int i = -4; i <= 4; ++i)  // a small ball to start from
    for (int j = -4; j <= 4; ++j)
      for (int k = -4; k <= 4; ++k) acc.setValue({i, j, k}, float((std::sqrt(double(i * i + j * j + k * k)) - 3) * dx));
  for (int v = 0; v < 64 && in.n >= 7; ++v) {
    // Coordinates near the ball, or anywhere in 32 bits (far apart), then the value.
    const uint8_t how = in.get<uint8_t>();
    openvdb::Coord c;
    for (int a = 0; a < 3; ++a) c[a] = (how & 1) ? in.get<int32_t>() >> (how >> 3) : int(in.get<int8_t>());
    acc.setValue(c, in.get<float>());
  }
  std::ostringstream out;
  openvdb::io::Stream(out).write(openvdb::GridPtrVec{g});
  return out.str();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  static const Fixture f;
  if (size > 0 && data[0] % 2 == 1) {
    const std::string bytes = grid_file(Reader{data + 1, size - 1});
    fuzz::write_scratch(f.sidecar, reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
    std::string text = f.scene_text;
    const size_t at = text.find("fnv1a64:");
    text.replace(at, text.find('"', at) - at, content_digest(bytes));
    fuzz::expect_clean([&] { model::parse_scene(text, f.dir + "/arm.json", f.dir); });
    return 0;
  }
  fuzz::write_scratch(f.sidecar, data, size);
  fuzz::expect_clean([&] { model::parse_scene(f.scene_text, f.dir + "/arm.json", f.dir); });
  return 0;
}
