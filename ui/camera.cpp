// Orbit camera math: spherical eye placement, look-at and perspective matrices, box framing.
#include "ui/camera.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace leman::ui {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kFrameMargin = 1.08;  // box fills ~93% of the view height

double radians(double deg) { return deg * kPi / 180.0; }

// Unit vector from the target towards the eye.
Vec3 back_direction(double yaw_deg, double pitch_deg) {
  const double yaw = radians(yaw_deg), pitch = radians(pitch_deg);
  return Vec3(std::cos(pitch) * std::sin(yaw), std::sin(pitch), std::cos(pitch) * std::cos(yaw));
}

// Right, up and back axes of the eye frame. Looking straight down (or up), +y is parallel to the
// view axis, so "up" becomes the horizontal direction the eye would tilt towards.
void eye_axes(double yaw_deg, double pitch_deg, Vec3& right, Vec3& up, Vec3& back) {
  back = back_direction(yaw_deg, pitch_deg);
  Vec3 world_up = Vec3::UnitY();
  if (std::abs(back.y()) > 0.9999) {
    const double yaw = radians(yaw_deg);
    world_up = -Vec3(std::sin(yaw), 0, std::cos(yaw)) * (back.y() > 0 ? 1 : -1);
  }
  right = world_up.cross(back).normalized();
  up = back.cross(right);
}

}  // namespace

Vec3 Camera::eye() const { return target + distance * back_direction(yaw_deg, pitch_deg); }

Mat4 Camera::view() const {
  Vec3 right, up, back;
  eye_axes(yaw_deg, pitch_deg, right, up, back);
  const Vec3 e = eye();
  Mat4 m = Mat4::Identity();
  m.block<1, 3>(0, 0) = right.transpose();
  m.block<1, 3>(1, 0) = up.transpose();
  m.block<1, 3>(2, 0) = back.transpose();
  m(0, 3) = -right.dot(e);
  m(1, 3) = -up.dot(e);
  m(2, 3) = -back.dot(e);
  return m;
}

Mat4 Camera::projection(double aspect) const {
  // Near/far bracket a sphere of `radius` around the target (twice as deep, for the floor grid);
  // near never drops below 1/500 of the distance so a 24-bit depth buffer keeps its precision.
  const double d = std::max(distance, 1e-9);
  const double r = radius > 0 ? radius : d * std::sin(radians(fov_deg) / 2);
  const double z_near = std::max(d - 2 * r, d * 2e-3);
  const double z_far = d + 3 * r;
  const double f = 1.0 / std::tan(radians(fov_deg) / 2);
  Mat4 p = Mat4::Zero();
  p(0, 0) = f / std::max(aspect, 1e-9);
  p(1, 1) = f;
  p(2, 2) = (z_far + z_near) / (z_near - z_far);
  p(2, 3) = 2 * z_far * z_near / (z_near - z_far);
  p(3, 2) = -1;
  return p;
}

Camera Camera::framing(const Box3& box, double yaw_deg, double pitch_deg) {
  check(!box.empty(), "camera framing: the bounding box is empty (nothing to frame)");
  Camera cam;
  cam.target = 0.5 * (box.min + box.max);
  cam.yaw_deg = yaw_deg;
  cam.pitch_deg = pitch_deg;
  cam.radius = std::max(0.5 * (box.max - box.min).norm(), 1e-6);
  Vec3 right, up, back;
  eye_axes(yaw_deg, pitch_deg, right, up, back);
  // Each corner c (relative to the target) must satisfy |c.up| <= t (d - c.back), and the same
  // for c.right, with t = tan(fov/2) / margin; the smallest such d frames the box exactly.
  const double t = std::tan(radians(cam.fov_deg) / 2) / kFrameMargin;
  double d = 0;
  for (int i = 0; i < 8; ++i) {
    const Vec3 corner((i & 1) ? box.max.x() : box.min.x(), (i & 2) ? box.max.y() : box.min.y(),
                      (i & 4) ? box.max.z() : box.min.z());
    const Vec3 c = corner - cam.target;
    const double extent = std::max(std::abs(c.dot(right)), std::abs(c.dot(up)));
    d = std::max(d, c.dot(back) + extent / t);
  }
  cam.distance = std::max(d, 1e-6);
  return cam;
}

}  // namespace leman::ui
