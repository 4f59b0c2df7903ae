#include "document/skin_checks.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "document/scene_io.h"
#include "implicit/superquadric.h"

using namespace leman;
using namespace leman::model;

namespace {

implicit::UnionQuery ball_at(const Vec3& centre, double r) {
  const implicit::Superquadric s{Vec3(r, r, r), 1, 1};
  Box3 b;
  b.extend(-s.axes);
  b.extend(s.axes);
  const implicit::LevelSet ls = implicit::LevelSet::from_field(
      [s](const Vec3& p) { return implicit::radial_distance(s, p); }, b, {0.002, 0.02});
  Aff3 a = Aff3::Identity();
  a.translation() = centre;
  return implicit::UnionQuery({{ls, a}});
}

}  // namespace

// A large triangle whose corners are all outside a ball but whose middle cuts 1 cm into it: the
// check samples the triangle, not only its corners.
TEST(SkinChecks, TriangleCuttingAMuscleIsFoundBetweenItsCorners) {
  const implicit::UnionQuery ball = ball_at(Vec3(0, 0, 0), 0.03);
  Positions x(3, 3);
  x << -0.1, 0.02, -0.1, 0.1, 0.02, -0.1, 0.0, 0.02, 0.15;
  Triangles t(1, 3);
  t << 0, 1, 2;
  const FrameCheck c = check_frame(x, t, nullptr, ball);
  EXPECT_EQ(c.self_intersections, 0);
  EXPECT_NEAR(c.surface_penetration, 0.01, 0.0015);
  EXPECT_EQ(c.deepest_triangle, 0);
  EXPECT_EQ(c.deepest_muscle, 0);
  // Pinned corners: the depth is reported apart.
  VecXi pin = VecXi::Constant(3, 0);
  const FrameCheck p = check_frame(x, t, &pin, ball);
  EXPECT_EQ(p.surface_penetration, 0);
  EXPECT_NEAR(p.pinned_surface_penetration, 0.01, 0.0015);
  // Lifted clear of the ball: nothing.
  x.col(1).setConstant(0.05);
  EXPECT_EQ(check_frame(x, t, nullptr, ball).surface_penetration, 0);
}

// Two triangles through each other count once; touching at a shared corner does not count.
TEST(SkinChecks, CrossingTrianglesAreCounted) {
  Positions x(6, 3);
  x << 0, 0, 0, 1, 0, 0, 0, 1, 0,  // in z = 0
      0.2, 0.2, -0.5, 0.3, 0.3, 0.5, 0.2, 0.4, 0.5;  // through it
  Triangles t(2, 3);
  t << 0, 1, 2, 3, 4, 5;
  EXPECT_EQ(check_frame(x, t, nullptr, implicit::UnionQuery()).self_intersections, 1);
  t << 0, 1, 2, 0, 4, 5;
  EXPECT_EQ(check_frame(x, t, nullptr, implicit::UnionQuery()).self_intersections, 0);
  x(0, 0) = std::nan("");
  EXPECT_THROW(check_frame(x, t, nullptr, implicit::UnionQuery()), Error);
}

// A hold between two keys of tension 1 is still; the flexion before it is not.
TEST(SkinChecks, StillPosturesAreRecognised) {
  const Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm_flex.json");
  EXPECT_FALSE(same_posture(s, 0.5, 0.55));
  EXPECT_TRUE(same_posture(s, 1.0, 1.7));
  EXPECT_TRUE(same_posture(s, 4.3, 5.0));
  EXPECT_FALSE(same_posture(s, 1.7, 1.9));
  Positions a = Positions::Zero(4, 3), b = a;
  b(2, 1) = 0.003;
  EXPECT_DOUBLE_EQ(largest_motion(a, b), 0.003);
}

// The largest area over rest area of the triangles with a free corner; all-pinned triangles and
// rest triangles of no area do not count.
TEST(SkinChecks, StretchIsTheLargestAreaOverRest) {
  Positions rest(5, 3);
  rest << 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 2, 2, 0;
  Triangles t(3, 3);
  t << 0, 1, 2, 1, 3, 2, 0, 3, 4;  // the last is degenerate at rest (0, (1, 1), (2, 2) on a line)
  EXPECT_EQ(largest_stretch(rest, rest, t, nullptr), 1.0);
  Positions x = rest;
  x(3, 0) = 3;  // the second triangle: base 1 (1,0)-(0,1), height doubled -> area x 3
  EXPECT_NEAR(largest_stretch(x, rest, t, nullptr), 3.0, 1e-12);
  // Its corners all pinned: only the first (unstretched) triangle counts.
  VecXi pin = VecXi::Constant(5, -1);
  pin[1] = pin[2] = pin[3] = 0;
  EXPECT_NEAR(largest_stretch(x, rest, t, &pin), 1.0, 1e-12);
  EXPECT_THROW(largest_stretch(x.topRows(4), rest, t, nullptr), Error);
}
