// Rotate and scale handles drawn around a selected muscle in the viewport: their lines, which
// handle is under the mouse, and what a drag from one point to another means. Screen maths only
// (no GL): pixels have their origin at the top left, y down, as mouse events do.
#pragma once
#include <optional>
#include <vector>

#include "core/types.h"
#include "ui/camera.h"

namespace leman::ui {

using Pixel = Eigen::Vector2d;

/// Pixel of world point p in a width x height view of `camera`; nothing behind the eye.
std::optional<Pixel> project(const Camera& camera, int width, int height, const Vec3& p);

enum class Handle { none, rotate_x, rotate_y, rotate_z, scale_x, scale_y, scale_z, scale_uniform };

/// Name of a handle as the modeler reports it ("rotate_x", ..., "scale_uniform", "none").
const char* handle_name(Handle h);

/// The handles of one selection: up to three rings (rotation about each ring axis, radius
/// `radius`; rotate_x is ring 0), a tip on each of `axes` at 1.2 radius (scale along it) and a
/// view-facing ring at 1.45 radius (uniform scale). A muscle has rings about its own axes; a
/// joint has one ring per DOF, about that DOF's axis, and no scale handles.
struct Gizmo {
  Vec3 center = Vec3::Zero();
  Mat3 axes = Mat3::Identity();  ///< unit columns, world: the scale axes
  std::vector<Vec3> rings = {Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitZ()};  ///< unit ring axes, world (at most 3)
  std::vector<int> ring_colors = {0, 1, 2};  ///< 0 red, 1 green, 2 blue, per ring
  double radius = 0.1;           ///< world units
  bool axial_scale = true;
  bool uniform_scale = true;
  /// Rings about the three axes (a muscle's handles).
  void rings_from_axes() {
    rings = {axes.col(0), axes.col(1), axes.col(2)};
    ring_colors = {0, 1, 2};
  }
};

/// A radius that keeps the handles the same size on screen (a fixed share of the view height
/// at the centre's depth).
double gizmo_radius(const Camera& camera, const Vec3& center);

struct GizmoLine {
  Vec3 a, b;
  Eigen::Vector4f color;
};

/// Appends a circle facing the camera, of `radius` (world units) around `center`, as `segments`
/// lines (the uniform-scale ring; the modeler's selection marker).
void add_screen_circle(std::vector<GizmoLine>& out, const Camera& camera, const Vec3& center, double radius,
                       const Eigen::Vector4f& color, int segments);

/// World-space line segments to draw, the `active` handle highlighted.
std::vector<GizmoLine> gizmo_lines(const Gizmo& g, const Camera& camera, Handle active);

/// The handle within `tolerance` pixels of `mouse`; tips first, then the uniform ring, then the
/// nearest rotation ring.
Handle gizmo_hit(const Gizmo& g, const Camera& camera, int width, int height, const Pixel& mouse,
                 double tolerance = 8);

/// A pixel that grabs handle h (gizmo_hit there returns h), for scripts; nothing when h is off
/// or hidden behind the others.
std::optional<Pixel> handle_pixel(const Gizmo& g, const Camera& camera, int width, int height,
                                  Handle h);

/// What a drag does: a world rotation about the centre (by `angle` radians about a ring's axis),
/// and scale factors along the gizmo's three axes (the selection's own axes).
struct GizmoDrag {
  Mat3 rotation = Mat3::Identity();
  double angle = 0;
  Vec3 scale = Vec3::Ones();
  /// The transform of world points about the centre: c + R S (p - c).
  Vec3 apply(const Gizmo& g, const Vec3& p) const;
  /// The same as an affine map.
  Aff3 transform(const Gizmo& g) const;
};

/// The drag of handle h from pixel `press` to pixel `now`. A ring turns by the angle swept
/// around the centre's pixel, a tip scales by the ratio of distances along its axis on screen,
/// the uniform ring by the ratio of distances from the centre; factors are kept in [0.05, 20].
GizmoDrag gizmo_drag(const Gizmo& g, const Camera& camera, int width, int height, Handle h,
                     const Pixel& press, const Pixel& now);

}  // namespace leman::ui
