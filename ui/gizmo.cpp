// Rotate / scale handles: geometry in world units, hit tests and drags in pixels.
#include "ui/gizmo.h"

#include <algorithm>
#include <cmath>

namespace leman::ui {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kRingSegments = 64;
constexpr double kTip = 1.2;       // scale tips, in gizmo radii from the centre
constexpr double kUniform = 1.45;  // the uniform-scale ring
constexpr double kMinFactor = 0.05, kMaxFactor = 20;

const Eigen::Vector4f kAxisColor[3] = {{0.93f, 0.30f, 0.25f, 1}, {0.35f, 0.85f, 0.35f, 1},
                                       {0.35f, 0.55f, 1.00f, 1}};
const Eigen::Vector4f kUniformColor{0.85f, 0.85f, 0.85f, 1};
const Eigen::Vector4f kActiveColor{1.00f, 0.88f, 0.20f, 1};

int axis_of(Handle h) {
  switch (h) {
    case Handle::rotate_x: case Handle::scale_x: return 0;
    case Handle::rotate_y: case Handle::scale_y: return 1;
    case Handle::rotate_z: case Handle::scale_z: return 2;
    default: return -1;
  }
}

bool is_rotate(Handle h) { return h == Handle::rotate_x || h == Handle::rotate_y || h == Handle::rotate_z; }
bool is_axial_scale(Handle h) { return h == Handle::scale_x || h == Handle::scale_y || h == Handle::scale_z; }

Handle rotate_handle(int k) { return k == 0 ? Handle::rotate_x : k == 1 ? Handle::rotate_y : Handle::rotate_z; }
Handle scale_handle(int k) { return k == 0 ? Handle::scale_x : k == 1 ? Handle::scale_y : Handle::scale_z; }

// Camera right and up (world), from the view matrix rows.
void screen_axes(const Camera& camera, Vec3& right, Vec3& up) {
  const Mat4 v = camera.view();
  right = v.block<1, 3>(0, 0).transpose();
  up = v.block<1, 3>(1, 0).transpose();
}

// Point at parameter t on ring k: a circle about the ring's axis, from a fixed perpendicular.
Vec3 ring_point(const Gizmo& g, int k, double t) {
  const Vec3 n = g.rings[size_t(k)];
  const Vec3 helper = std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 a = n.cross(helper).normalized(), b = n.cross(a);
  return g.center + g.radius * (std::cos(t) * a + std::sin(t) * b);
}

int ring_count(const Gizmo& g) { return int(std::min<size_t>(g.rings.size(), 3)); }

Vec3 screen_circle_point(const Camera& camera, const Vec3& center, double radius, double t) {
  Vec3 right, up;
  screen_axes(camera, right, up);
  return center + radius * (std::cos(t) * right + std::sin(t) * up);
}

Vec3 uniform_point(const Gizmo& g, const Camera& camera, double t) {
  return screen_circle_point(camera, g.center, kUniform * g.radius, t);
}

Vec3 tip_point(const Gizmo& g, int k) { return g.center + kTip * g.radius * g.axes.col(k); }

double segment_distance(const Pixel& p, const Pixel& a, const Pixel& b) {
  const Pixel ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

// Pixel distance from `mouse` to the projected ring k (infinite when it is behind the eye).
double ring_distance(const Gizmo& g, const Camera& camera, int w, int h, int k, const Pixel& mouse) {
  double best = 1e300;
  std::optional<Pixel> prev = project(camera, w, h, ring_point(g, k, 0));
  for (int i = 1; i <= kRingSegments; ++i) {
    const std::optional<Pixel> cur = project(camera, w, h, ring_point(g, k, 2 * kPi * i / kRingSegments));
    if (prev && cur) best = std::min(best, segment_distance(mouse, *prev, *cur));
    prev = cur;
  }
  return best;
}

}  // namespace

std::optional<Pixel> project(const Camera& camera, int width, int height, const Vec3& p) {
  const Eigen::Vector4d clip =
      camera.projection(double(width) / std::max(height, 1)) * camera.view() * Eigen::Vector4d(p.x(), p.y(), p.z(), 1);
  if (!(clip.w() > 1e-12)) return std::nullopt;
  const double x = clip.x() / clip.w(), y = clip.y() / clip.w();
  return Pixel((x + 1) * 0.5 * width, (1 - y) * 0.5 * height);
}

const char* handle_name(Handle h) {
  switch (h) {
    case Handle::rotate_x: return "rotate_x";
    case Handle::rotate_y: return "rotate_y";
    case Handle::rotate_z: return "rotate_z";
    case Handle::scale_x: return "scale_x";
    case Handle::scale_y: return "scale_y";
    case Handle::scale_z: return "scale_z";
    case Handle::scale_uniform: return "scale_uniform";
    case Handle::none: break;
  }
  return "none";
}

double gizmo_radius(const Camera& camera, const Vec3& center) {
  const Vec3 forward = (camera.target - camera.eye()).normalized();
  const double depth = std::max((center - camera.eye()).dot(forward), 1e-6);
  return 0.11 * 2 * depth * std::tan(camera.fov_deg * kPi / 360.0);
}

void add_screen_circle(std::vector<GizmoLine>& out, const Camera& camera, const Vec3& center, double radius,
                       const Eigen::Vector4f& color, int segments) {
  for (int i = 0; i < segments; ++i)
    out.push_back({screen_circle_point(camera, center, radius, 2 * kPi * i / segments),
                   screen_circle_point(camera, center, radius, 2 * kPi * (i + 1) / segments), color});
}

std::vector<GizmoLine> gizmo_lines(const Gizmo& g, const Camera& camera, Handle active) {
  std::vector<GizmoLine> out;
  const Vec3 to_eye = camera.eye() - g.center;
  for (int k = 0; k < ring_count(g); ++k) {
      const int colour = size_t(k) < g.ring_colors.size() ? std::clamp(g.ring_colors[size_t(k)], 0, 2) : k;
      const Eigen::Vector4f c = active == rotate_handle(k) ? kActiveColor : kAxisColor[colour];
      Eigen::Vector4f dim = c;
      dim[3] = 0.3f;  // the far half of the ring, behind the selection
      for (int i = 0; i < kRingSegments; ++i) {
        const Vec3 a = ring_point(g, k, 2 * kPi * i / kRingSegments);
        const Vec3 b = ring_point(g, k, 2 * kPi * (i + 1) / kRingSegments);
        out.push_back({a, b, (0.5 * (a + b) - g.center).dot(to_eye) >= 0 ? c : dim});
      }
    }
  if (g.axial_scale) {
    Vec3 right, up;
    screen_axes(camera, right, up);
    const double s = 0.06 * g.radius;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector4f c = active == scale_handle(k) ? kActiveColor : kAxisColor[k];
      const Vec3 t = tip_point(g, k);
      out.push_back({g.center + 0.15 * g.radius * g.axes.col(k), t, c});
      const Vec3 q[4] = {t + s * (right + up), t + s * (up - right), t - s * (right + up), t + s * (right - up)};
      for (int i = 0; i < 4; ++i) out.push_back({q[i], q[(i + 1) % 4], c});
    }
  }
  if (g.uniform_scale) {
    add_screen_circle(out, camera, g.center, kUniform * g.radius,
                      active == Handle::scale_uniform ? kActiveColor : kUniformColor, kRingSegments);
  }
  return out;
}

Handle gizmo_hit(const Gizmo& g, const Camera& camera, int w, int h, const Pixel& mouse, double tolerance) {
  const std::optional<Pixel> cp = project(camera, w, h, g.center);
  if (!cp) return Handle::none;
  if (g.axial_scale) {
    Handle best = Handle::none;
    double best_d = 1.5 * tolerance;
    for (int k = 0; k < 3; ++k)
      if (const auto tp = project(camera, w, h, tip_point(g, k)); tp && (mouse - *tp).norm() < best_d) {
        best_d = (mouse - *tp).norm();
        best = scale_handle(k);
      }
    if (best != Handle::none) return best;
  }
  if (g.uniform_scale) {
    if (const auto up = project(camera, w, h, uniform_point(g, camera, 0))) {
      const double r = (*up - *cp).norm();
      if (std::abs((mouse - *cp).norm() - r) < tolerance) return Handle::scale_uniform;
    }
  }
  {
    Handle best = Handle::none;
    double best_d = tolerance;
    for (int k = 0; k < ring_count(g); ++k) {
      const double d = ring_distance(g, camera, w, h, k, mouse);
      if (d < best_d) {
        best_d = d;
        best = rotate_handle(k);
      }
    }
    return best;
  }
  return Handle::none;
}

std::optional<Pixel> handle_pixel(const Gizmo& g, const Camera& camera, int w, int h, Handle which) {
  std::vector<Vec3> tries;
  if (is_axial_scale(which) && g.axial_scale) {
    tries.push_back(tip_point(g, axis_of(which)));
  } else if (which == Handle::scale_uniform && g.uniform_scale) {
    for (int i = 0; i < 24; ++i) tries.push_back(uniform_point(g, camera, 2 * kPi * (i + 0.5) / 24));
  } else if (is_rotate(which) && axis_of(which) < ring_count(g)) {
    // The near half first: that is the part of the ring a user grabs.
    const Vec3 to_eye = camera.eye() - g.center;
    std::vector<std::pair<double, Vec3>> ring;
    for (int i = 0; i < kRingSegments; ++i) {
      const Vec3 p = ring_point(g, axis_of(which), 2 * kPi * (i + 0.5) / kRingSegments);
      ring.emplace_back(-(p - g.center).dot(to_eye), p);
    }
    std::stable_sort(ring.begin(), ring.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    for (const auto& [key, p] : ring) tries.push_back(p);
  }
  for (const Vec3& p : tries)
    if (const auto px = project(camera, w, h, p); px && gizmo_hit(g, camera, w, h, *px) == which) return px;
  return std::nullopt;
}

Vec3 GizmoDrag::apply(const Gizmo& g, const Vec3& p) const { return transform(g) * p; }

Aff3 GizmoDrag::transform(const Gizmo& g) const {
  Aff3 t = Aff3::Identity();
  t.linear() = rotation * g.axes * scale.asDiagonal() * g.axes.transpose();
  t.translation() = g.center - t.linear() * g.center;
  return t;
}

GizmoDrag gizmo_drag(const Gizmo& g, const Camera& camera, int w, int h, Handle which,
                     const Pixel& press, const Pixel& now) {
  GizmoDrag d;
  const std::optional<Pixel> cp = project(camera, w, h, g.center);
  if (!cp) return d;
  const Pixel v0 = press - *cp, v1 = now - *cp;
  if (is_rotate(which)) {
    if (axis_of(which) >= ring_count(g) || v0.norm() < 2 || v1.norm() < 2) return d;
    // The angle swept on screen (y down, so positive is clockwise as seen), turned into a
    // right-handed angle about the axis by the side of the ring the eye is on.
    const double swept = std::atan2(v0.x() * v1.y() - v0.y() * v1.x(), v0.dot(v1));
    const Vec3 a = g.rings[size_t(axis_of(which))];
    const Vec3 forward = g.center - camera.eye();
    d.angle = a.dot(forward) < 0 ? -swept : swept;
    d.rotation = Eigen::AngleAxisd(d.angle, a).toRotationMatrix();
  } else if (is_axial_scale(which)) {
    const int k = axis_of(which);
    const std::optional<Pixel> tp = project(camera, w, h, tip_point(g, k));
    if (!tp) return d;
    const Pixel u = *tp - *cp;
    const double len2 = u.squaredNorm();
    if (len2 < 16) return d;  // the axis points at the eye: no length on screen to drag
    const double a0 = v0.dot(u) / len2, a1 = v1.dot(u) / len2;
    if (a0 < 0.05) return d;
    d.scale[k] = std::clamp(a1 / a0, kMinFactor, kMaxFactor);
  } else if (which == Handle::scale_uniform) {
    if (v0.norm() < 2) return d;
    d.scale.setConstant(std::clamp(v1.norm() / v0.norm(), kMinFactor, kMaxFactor));
  }
  return d;
}

}  // namespace leman::ui
