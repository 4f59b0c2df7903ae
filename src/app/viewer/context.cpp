#include "app/viewer/context.h"

#include <algorithm>

#include "rig/animation.h"

namespace leman::app {

model::Pose Context::pose() const {
  const model::Scene& s = scene();
  if (view.preview_pose) return *view.preview_pose;
  if (view.use_animation && !s.animation.keys.empty()) return model::evaluate(s.skeleton, s.animation, view.time, &s.pose);
  return s.pose;
}

void Context::size(int& width, int& height) const {
  width = height = 1;
  window.framebuffer_size(width, height);
}

Vec3 Context::view_dir() const { return (view.camera.target - view.camera.eye()).normalized(); }

Vec3 Context::ray(double mx, double my) const {
  int w = 1, h = 1;
  size(w, h);
  const ui::Camera& cam = view.camera;
  const Mat4 inv = (cam.projection(double(w) / std::max(h, 1)) * cam.view()).inverse();
  const double x = 2 * mx / std::max(w, 1) - 1, y = 1 - 2 * my / std::max(h, 1);
  Eigen::Vector4d a = inv * Eigen::Vector4d(x, y, -1, 1), b = inv * Eigen::Vector4d(x, y, 1, 1);
  return (b.head<3>() / b[3] - a.head<3>() / a[3]).normalized();
}

Vec3 Context::point_at_depth(double mx, double my, double depth) const {
  const Vec3 d = ray(mx, my);
  return view.camera.eye() + d * (depth / std::max(d.dot(view_dir()), 1e-6));
}

}  // namespace leman::app
