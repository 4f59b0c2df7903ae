#include "app/viewer/gizmos.h"

#include "rig/skeleton.h"

namespace leman::app {

std::optional<ui::Gizmo> muscle_gizmo(const Context& c) {
  const ViewState& v = c.view;
  const model::Rig* rig = c.stage.rig();
  if (v.selection != Selection::muscle || v.muscle < 0 || !rig || !v.show.muscles) return std::nullopt;
  const model::Scene& s = c.scene();
  if (size_t(v.muscle) >= s.muscles.size()) return std::nullopt;
  const auto acts = c.activations();
  const auto xf = rig->muscle_transforms(c.joints(), &acts);
  if (size_t(v.muscle) >= xf.size()) return std::nullopt;
  const Aff3& a = xf[size_t(v.muscle)];
  ui::Gizmo g;
  g.center = a.translation();
  const Vec3 x = a.linear().col(0).normalized();
  const Vec3 y = (a.linear().col(1) - a.linear().col(1).dot(x) * x).normalized();
  g.axes.col(0) = x;
  g.axes.col(1) = y;
  g.axes.col(2) = x.cross(y);
  g.rings_from_axes();
  g.radius = ui::gizmo_radius(v.camera, g.center);
  const model::Muscle& m = s.muscles[size_t(v.muscle)];
  g.axial_scale = !m.sculpted && m.kind == model::MuscleKind::superquadric;
  g.uniform_scale = !m.sculpted;
  return g;
}

std::optional<ui::Gizmo> joint_gizmo(const Context& c) {
  const ViewState& v = c.view;
  const model::Scene& s = c.scene();
  if (v.joint < 0 || size_t(v.joint) >= s.skeleton.joints.size() || !v.show.bones) return std::nullopt;
  const model::Joint& jt = s.skeleton.joints[size_t(v.joint)];
  if (jt.dofs.empty()) return std::nullopt;
  const model::Pose pose = c.pose();
  const auto joints = s.skeleton.forward(pose);
  Mat3 frame = (jt.parent >= 0 ? Mat3(joints[size_t(jt.parent)].linear()) : Mat3::Identity()) *
               model::euler_xyz_deg(jt.rest_rotation);
  ui::Gizmo g;
  g.center = joints[size_t(v.joint)].translation();
  g.axes = joints[size_t(v.joint)].linear();
  g.rings.clear();
  g.ring_colors.clear();
  const long off = s.skeleton.dof_offset(v.joint);
  for (size_t d = 0; d < jt.dofs.size() && d < 3; ++d) {
    const int k = jt.dofs[d].axis == 'x' ? 0 : jt.dofs[d].axis == 'y' ? 1 : 2;
    g.rings.push_back(frame.col(k));
    g.ring_colors.push_back(k);
    frame = frame * model::axis_rotation_deg(jt.dofs[d].axis, pose.dofs[off + long(d)]);
  }
  g.radius = 0.6 * ui::gizmo_radius(v.camera, g.center);
  g.axial_scale = g.uniform_scale = false;
  return g;
}

std::optional<ui::Gizmo> selection_gizmo(const Context& c) {
  return c.view.selection == Selection::joint ? joint_gizmo(c) : muscle_gizmo(c);
}

ui::Handle hovered_handle(const Context& c, const ui::Gizmo& g, bool dragging) {
  if (dragging || c.window.ui_wants_mouse()) return ui::Handle::none;
  return handle_at_pointer(c, g);
}

ui::Handle handle_at_pointer(const Context& c, const ui::Gizmo& g) {
  int w = 1, h = 1;
  c.size(w, h);
  return ui::gizmo_hit(g, c.view.camera, w, h, ui::Pixel(c.input.x, c.input.y));
}

}  // namespace leman::app
