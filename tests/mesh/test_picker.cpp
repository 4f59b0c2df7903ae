#include "mesh/picker.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

using namespace leman;
using namespace leman::mesh;

namespace {

// A grid of n x n quads in the plane z = 0, [0,1]^2, two triangles per quad.
void grid(int n, Positions& v, Triangles& f) {
  v.resize((n + 1) * (n + 1), 3);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) v.row(j * (n + 1) + i) << double(i) / n, double(j) / n, 0.0;
  f.resize(2 * n * n, 3);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i;
      f.row(2 * (j * n + i)) << a, a + 1, a + n + 2;
      f.row(2 * (j * n + i) + 1) << a, a + n + 2, a + n + 1;
    }
}

}  // namespace

TEST(Picker, ARayAtAKnownFaceHitsThatFaceWithItsBarycentrics) {
  Positions v;
  Triangles f;
  grid(10, v, f);
  Picker p;
  const int id = p.add_mesh(v, f, true);
  // Inside quad (3, 7): x in [0.3, 0.4], y in [0.7, 0.8]; below the diagonal is triangle 2*(73).
  const auto hit = p.pick(Vec3(0.38, 0.71, 1.0), Vec3(0, 0, -1));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->mesh, id);
  EXPECT_EQ(hit->triangle, 2 * 73);
  EXPECT_NEAR(hit->distance, 1.0, 1e-6);
  const Vec3 p0 = v.row(f(hit->triangle, 0)), p1 = v.row(f(hit->triangle, 1)), p2 = v.row(f(hit->triangle, 2));
  const Vec3 q = (1 - hit->u - hit->v) * p0 + hit->u * p1 + hit->v * p2;
  EXPECT_LT((q - Vec3(0.38, 0.71, 0)).norm(), 1e-6);
  EXPECT_FALSE(p.pick(Vec3(2, 2, 1), Vec3(0, 0, -1)));
  EXPECT_FALSE(p.pick(Vec3(0.5, 0.5, 1), Vec3(0, 0, 1)));  // pointing away
}

TEST(Picker, DeformedMeshIsRefittedAndStaticMeshesCompete) {
  Positions v;
  Triangles f;
  grid(8, v, f);
  Picker p;
  const int skin = p.add_mesh(v, f, true);
  Positions wall = v;
  wall.col(2).setConstant(-0.5);
  const int floor = p.add_mesh(wall, f, false);
  auto hit = p.pick(Vec3(0.5, 0.5, 1), Vec3(0, 0, -1));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->mesh, skin);
  // Lift the skin to z = 0.25: the same ray hits it earlier; move it away: the floor is hit.
  Positions lifted = v;
  lifted.col(2).setConstant(0.25);
  p.update(skin, lifted);
  hit = p.pick(Vec3(0.5, 0.5, 1), Vec3(0, 0, -1));
  ASSERT_TRUE(hit);
  EXPECT_NEAR(hit->distance, 0.75, 1e-6);
  lifted.col(0).array() += 5.0;
  p.update(skin, lifted);
  hit = p.pick(Vec3(0.5, 0.5, 1), Vec3(0, 0, -1));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->mesh, floor);
  EXPECT_NEAR(hit->point.z(), -0.5, 1e-6);
}

TEST(Picker, BadInputIsRefused) {
  Positions v = Positions::Zero(3, 3);
  Triangles f(1, 3);
  f << 0, 1, 5;
  Picker p;
  EXPECT_THROW(p.add_mesh(v, f, false), Error);
  f << 0, 1, 2;
  const int id = p.add_mesh(v, f, true);
  EXPECT_THROW(p.update(id, Positions::Zero(4, 3)), Error);
  EXPECT_THROW(p.update(7, v), Error);
}

// A mesh placed by a transform: built once in its own frame, moved by set_transform only; it
// competes with the other meshes for the nearest hit.
TEST(Picker, PlacedMeshesMoveByTransform) {
  Positions v;
  Triangles f;
  grid(8, v, f);  // the unit square at z = 0
  Picker p;
  const int muscle = p.add_placed_mesh(v, f);
  Positions wall = v;
  wall.col(2).setConstant(-0.5);
  const int floor = p.add_mesh(wall, f, false);
  auto hit = p.pick(Vec3(0.5, 0.5, 1), Vec3(0, 0, -1));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->mesh, muscle);
  EXPECT_NEAR(hit->distance, 1.0, 1e-6);
  // Lifted by 0.3 and turned a quarter about z around the square's centre.
  Aff3 t = Aff3::Identity();
  t.translate(Vec3(0.5, 0.5, 0.3)).rotate(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ())).translate(Vec3(-0.5, -0.5, 0));
  p.set_transform(muscle, t);
  hit = p.pick(Vec3(0.38, 0.71, 1), Vec3(0, 0, -1));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->mesh, muscle);
  EXPECT_NEAR(hit->point.z(), 0.3, 1e-6);
  // The barycentrics refer to the mesh's own triangle, in its own frame.
  const Vec3 q = (1 - hit->u - hit->v) * Vec3(v.row(f(hit->triangle, 0))) + hit->u * Vec3(v.row(f(hit->triangle, 1))) +
                 hit->v * Vec3(v.row(f(hit->triangle, 2)));
  EXPECT_LT((t * q - hit->point).norm(), 1e-5);
  // Moved away, the floor behind it is hit.
  t.pretranslate(Vec3(5, 0, 0));
  p.set_transform(muscle, t);
  hit = p.pick(Vec3(0.5, 0.5, 1), Vec3(0, 0, -1));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->mesh, floor);
  EXPECT_THROW(p.update(muscle, v), Error);
  EXPECT_THROW(p.set_transform(floor, t), Error);
  Aff3 bad = t;
  bad.translation().x() = std::nan("");
  EXPECT_THROW(p.set_transform(muscle, bad), Error);
}

// Nothing that is not finite reaches Embree (it asserts): such a ray hits nothing, such a mesh
// is refused, and a skin update that went non-finite keeps the last positions.
TEST(Picker, NonFiniteRaysAndMeshesNeverReachEmbree) {
  Positions v;
  Triangles f;
  grid(4, v, f);
  Picker p;
  const int id = p.add_mesh(v, f, true);
  EXPECT_FALSE(p.pick(Vec3(1e308 * 10, 0, 1), Vec3(0, 0, -1)));
  EXPECT_FALSE(p.pick(Vec3(0.5, 0.5, 1), Vec3(std::nan(""), 0, -1)));
  EXPECT_FALSE(p.pick(Vec3(1e300, 0.5, 1), Vec3(0, 0, -1)));
  EXPECT_FALSE(p.pick(Vec3(0.5, 0.5, 1), Vec3::Zero()));
  Positions bad = v;
  bad(3, 0) = 1e308;
  EXPECT_THROW(p.add_mesh(bad, f, false), Error);
  p.update(id, bad);  // ignored
  const auto hit = p.pick(Vec3(0.3, 0.3, 1), Vec3(0, 0, -1));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->mesh, id);
}
