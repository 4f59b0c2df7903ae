// A ring per DOF around the selected joint: a plain left drag on one turns that DOF within its
// limits, previewed like inverse kinematics, and the release is one set_pose.
#include <algorithm>
#include <cmath>

#include "app/viewer/actions.h"
#include "app/viewer/gizmos.h"
#include "app/viewer/tools/tool.h"

namespace leman::app {
namespace {

class PoseRingsTool : public Tool {
 public:
  const char* name() const override { return "pose rings"; }

  bool on_press(Context& c, const PointerEvent& e) override {
    if (e.button != 0 || e.shift || e.ctrl || e.alt || c.view.selection != Selection::joint) return false;
    const auto g = joint_gizmo(c);
    if (!g) return false;
    const ui::Handle hit = handle_at_pointer(c, *g);
    if (hit == ui::Handle::none) return false;
    handle_ = hit;
    gizmo_ = *g;
    press_ = ui::Pixel(c.input.x, c.input.y);
    drag_ = ui::GizmoDrag();
    pose_at_press_ = c.pose();
    c.view.preview_pose = pose_at_press_;
    return true;
  }

  void on_drag(Context& c, double, double) override {
    int w = 1, h = 1;
    c.size(w, h);
    drag_ = ui::gizmo_drag(gizmo_, c.view.camera, w, h, handle_, press_, ui::Pixel(c.input.x, c.input.y));
    if (c.view.preview_pose) pose_from_ring(c);
  }

  void on_release(Context& c, const PointerEvent&) override {
    if (c.view.preview_pose) {
      const model::Pose p = *c.view.preview_pose;
      c.view.preview_pose.reset();
      if (drag_.angle != 0) commit_pose(c, p);
      drag_ = ui::GizmoDrag();
    }
    handle_ = ui::Handle::none;
  }

  void draw_overlay(const Context& c, bool active, bool dragging, std::vector<ui::GizmoLine>& out) const override {
    if (c.view.selection != Selection::joint) return;
    if (const auto g = joint_gizmo(c))  // at the previewed posture while dragging
      append(out, ui::gizmo_lines(*g, c.view.camera, active ? handle_ : hovered_handle(c, *g, dragging)));
  }

 private:
  // The selected joint's DOF under the dragged ring: its value at the press plus the angle
  // swept, within its limits.
  void pose_from_ring(Context& c) const {
    const model::Scene& s = c.scene();
    const int k = handle_ == ui::Handle::rotate_x ? 0 : handle_ == ui::Handle::rotate_y ? 1 : 2;
    const int j = c.view.joint;
    if (j < 0 || size_t(j) >= s.skeleton.joints.size()) return;
    const model::Joint& jt = s.skeleton.joints[size_t(j)];
    if (size_t(k) >= jt.dofs.size()) return;
    const long i = s.skeleton.dof_offset(j) + k;
    model::Pose p = pose_at_press_;
    p.dofs[i] = std::clamp(pose_at_press_.dofs[i] + drag_.angle * 180.0 / M_PI, jt.dofs[size_t(k)].min_deg,
                           jt.dofs[size_t(k)].max_deg);
    c.view.preview_pose = p;
  }

  ui::Handle handle_ = ui::Handle::none;
  ui::Gizmo gizmo_;  // the rings as they were at the press
  ui::Pixel press_ = ui::Pixel::Zero();
  ui::GizmoDrag drag_;
  model::Pose pose_at_press_;
};

}  // namespace

std::unique_ptr<Tool> make_pose_rings_tool() { return std::make_unique<PoseRingsTool>(); }

}  // namespace leman::app
