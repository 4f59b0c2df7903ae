// Rotate / scale handles: projection, hit tests and the meaning of drags, for a camera whose
// screen directions are known (looking down -z: +x is right, +y is up).
#include <gtest/gtest.h>

#include <cmath>

#include "ui/gizmo.h"

using namespace leman;
using namespace leman::ui;

namespace {

constexpr int kW = 800, kH = 600;

Camera front_camera() {
  Camera c;
  c.target = Vec3(0.1, 0.2, 0);
  c.distance = 2;
  return c;
}

Gizmo centred(const Camera& c) {
  Gizmo g;
  g.center = c.target;
  g.radius = gizmo_radius(c, g.center);
  return g;
}

}  // namespace

TEST(Gizmo, ProjectsTheTargetToTheCentreAndRightToTheRight) {
  const Camera c = front_camera();
  const auto mid = project(c, kW, kH, c.target);
  ASSERT_TRUE(mid);
  EXPECT_NEAR(mid->x(), kW / 2.0, 1e-9);
  EXPECT_NEAR(mid->y(), kH / 2.0, 1e-9);
  const auto right = project(c, kW, kH, c.target + Vec3(0.1, 0, 0));
  const auto up = project(c, kW, kH, c.target + Vec3(0, 0.1, 0));
  EXPECT_GT(right->x(), mid->x() + 10);
  EXPECT_LT(up->y(), mid->y() - 10);  // y down
  EXPECT_FALSE(project(c, kW, kH, c.eye() + Vec3(0, 0, 1)));  // behind the eye
}

TEST(Gizmo, EveryHandleHasAPixelThatGrabsItAndFarAwayGrabsNothing) {
  const Camera c = front_camera();
  Gizmo g = centred(c);
  // Turn the gizmo so no ring is edge-on.
  g.axes = (Eigen::AngleAxisd(0.5, Vec3::UnitY()) * Eigen::AngleAxisd(0.4, Vec3::UnitX())).toRotationMatrix();
  g.rings_from_axes();
  for (Handle h : {Handle::rotate_x, Handle::rotate_y, Handle::rotate_z, Handle::scale_x, Handle::scale_y,
                   Handle::scale_z, Handle::scale_uniform}) {
    const auto px = handle_pixel(g, c, kW, kH, h);
    ASSERT_TRUE(px) << handle_name(h);
    EXPECT_EQ(gizmo_hit(g, c, kW, kH, *px), h) << handle_name(h);
  }
  EXPECT_EQ(gizmo_hit(g, c, kW, kH, Pixel(5, 5)), Handle::none);
  // Switched-off handles are neither hit nor offered.
  g.axial_scale = false;
  EXPECT_FALSE(handle_pixel(g, c, kW, kH, Handle::scale_x));
  g.uniform_scale = false;
  EXPECT_FALSE(handle_pixel(g, c, kW, kH, Handle::scale_uniform));
  EXPECT_TRUE(handle_pixel(g, c, kW, kH, Handle::rotate_z));
  EXPECT_FALSE(gizmo_lines(g, c, Handle::none).empty());
}

// A quarter turn counter-clockwise on screen about the axis pointing at the eye is a right-handed
// quarter turn: +x goes to +y.
TEST(Gizmo, DraggingARingTurnsAboutItsAxisTheWayTheMouseGoes) {
  const Camera c = front_camera();
  const Gizmo g = centred(c);
  const Pixel cp = *project(c, kW, kH, g.center);
  const double r = 50;
  const GizmoDrag d = gizmo_drag(g, c, kW, kH, Handle::rotate_z, cp + Pixel(r, 0), cp + Pixel(0, -r));
  EXPECT_LT((d.rotation * Vec3::UnitX() - Vec3::UnitY()).norm(), 1e-9);
  EXPECT_EQ(d.scale, Vec3::Ones());
  // The same mouse path about +x, seen edge-on from the front, still turns about x only.
  const GizmoDrag dx = gizmo_drag(g, c, kW, kH, Handle::rotate_x, cp + Pixel(r, 0), cp + Pixel(0, -r));
  EXPECT_LT((dx.rotation * Vec3::UnitX() - Vec3::UnitX()).norm(), 1e-9);
  // Seen from behind (the z axis pointing away), the same screen motion turns the other way.
  Camera back = c;
  back.yaw_deg = 180;
  const Pixel bp = *project(back, kW, kH, g.center);
  const GizmoDrag db = gizmo_drag(g, back, kW, kH, Handle::rotate_z, bp + Pixel(r, 0), bp + Pixel(0, -r));
  EXPECT_LT((db.rotation * Vec3::UnitX() + Vec3::UnitY()).norm(), 1e-9);
}

TEST(Gizmo, DraggingATipScalesAlongItsAxisAndTheRingScalesUniformly) {
  const Camera c = front_camera();
  const Gizmo g = centred(c);
  const Pixel cp = *project(c, kW, kH, g.center);
  const Pixel tip = *handle_pixel(g, c, kW, kH, Handle::scale_x);
  const GizmoDrag d = gizmo_drag(g, c, kW, kH, Handle::scale_x, tip, cp + 1.5 * (tip - cp));
  EXPECT_NEAR(d.scale.x(), 1.5, 1e-9);
  EXPECT_EQ(d.scale.y(), 1.0);
  EXPECT_EQ(d.scale.z(), 1.0);
  // Sideways motion does not scale; dragging through the centre stops at the smallest factor.
  EXPECT_NEAR(gizmo_drag(g, c, kW, kH, Handle::scale_x, tip, tip + Pixel(0, 40)).scale.x(), 1.0, 1e-9);
  EXPECT_EQ(gizmo_drag(g, c, kW, kH, Handle::scale_x, tip, cp - (tip - cp)).scale.x(), 0.05);
  const Pixel ring = *handle_pixel(g, c, kW, kH, Handle::scale_uniform);
  const GizmoDrag u = gizmo_drag(g, c, kW, kH, Handle::scale_uniform, ring, cp + 0.5 * (ring - cp));
  EXPECT_NEAR(u.scale.x(), 0.5, 1e-9);
  EXPECT_EQ(u.scale.x(), u.scale.y());
  EXPECT_EQ(u.scale.y(), u.scale.z());
  // apply() scales about the centre along the gizmo's axes.
  const Vec3 p = g.center + Vec3(0.2, 0.1, 0);
  EXPECT_LT((d.apply(g, p) - (g.center + Vec3(0.3, 0.1, 0))).norm(), 1e-12);
}

// A joint's handles: one ring per DOF, about that DOF's axis; the drag reports the angle.
TEST(Gizmo, JointRingsFollowTheirDofAxes) {
  const Camera c = front_camera();
  Gizmo g = centred(c);
  g.axial_scale = g.uniform_scale = false;
  const Vec3 tilted = Vec3(0.2, 0.1, 1).normalized();
  g.rings = {tilted};
  g.ring_colors = {2};
  EXPECT_TRUE(handle_pixel(g, c, kW, kH, Handle::rotate_x));
  EXPECT_FALSE(handle_pixel(g, c, kW, kH, Handle::rotate_y));
  EXPECT_FALSE(handle_pixel(g, c, kW, kH, Handle::scale_uniform));
  const Pixel cp = *project(c, kW, kH, g.center);
  const GizmoDrag d = gizmo_drag(g, c, kW, kH, Handle::rotate_x, cp + Pixel(40, 0), cp + Pixel(0, -40));
  EXPECT_NEAR(d.angle, M_PI / 2, 1e-9);
  EXPECT_LT((d.rotation * tilted - tilted).norm(), 1e-12);  // about the DOF's axis
  EXPECT_EQ(gizmo_drag(g, c, kW, kH, Handle::rotate_y, cp + Pixel(40, 0), cp + Pixel(0, -40)).angle, 0);
}
