// Rotate and scale handles on the selected muscle: a plain left drag on a handle turns or scales
// it, previewed live, and the release is one set_muscle.
#include "app/viewer/gizmos.h"
#include "app/viewer/tools/tool.h"
#include "rig/skeleton.h"

namespace leman::app {
namespace {

class MuscleHandlesTool : public Tool {
 public:
  const char* name() const override { return "muscle handles"; }

  bool on_press(Context& c, const PointerEvent& e) override {
    if (e.button != 0 || e.shift || e.ctrl || e.alt || c.view.selection == Selection::joint || c.view.sculpt.on)
      return false;
    const auto g = muscle_gizmo(c);
    if (!g) return false;
    const ui::Handle hit = handle_at_pointer(c, *g);
    if (hit == ui::Handle::none) return false;
    handle_ = hit;
    gizmo_ = *g;
    press_ = ui::Pixel(c.input.x, c.input.y);
    drag_ = ui::GizmoDrag();
    return true;
  }

  void on_drag(Context& c, double, double) override {
    int w = 1, h = 1;
    c.size(w, h);
    drag_ = ui::gizmo_drag(gizmo_, c.view.camera, w, h, handle_, press_, ui::Pixel(c.input.x, c.input.y));
  }

  void on_release(Context& c, const PointerEvent&) override {
    commit(c);
    handle_ = ui::Handle::none;
  }

  void place_muscles(const Context& c, std::vector<Aff3>& xf) const override {
    const int m = c.view.muscle;
    if (c.view.selection == Selection::muscle && m >= 0 && size_t(m) < xf.size())
      xf[size_t(m)] = drag_.transform(gizmo_) * xf[size_t(m)];
  }

  void draw_overlay(const Context& c, bool active, bool dragging, std::vector<ui::GizmoLine>& out) const override {
    if (active) {  // the handles as dragged: turned, and stretched with the muscle
      ui::Gizmo g = gizmo_;
      g.axes = drag_.rotation * g.axes;
      for (Vec3& r : g.rings) r = drag_.rotation * r;
      append(out, ui::gizmo_lines(g, c.view.camera, handle_));
      return;
    }
    // Sculpt mode shows the brush cursor instead: the handles would hide it and catch the drag.
    if (c.view.selection == Selection::joint || c.view.sculpt.on) return;
    if (const auto g = muscle_gizmo(c)) append(out, ui::gizmo_lines(*g, c.view.camera, hovered_handle(c, *g, dragging)));
  }

 private:
  // A handle drag as one set_muscle: the world rotation taken into the link frame (new Euler
  // angles, the ones nearest the old), or the muscle's semi-axes (or blobby keys) scaled.
  void commit(Context& c) {
    const ui::GizmoDrag d = drag_;
    drag_ = ui::GizmoDrag();
    const ViewState& v = c.view;
    if (v.selection != Selection::muscle || v.muscle < 0) return;
    const model::Scene& s = c.scene();
    if (size_t(v.muscle) >= s.muscles.size()) return;
    const model::Muscle& m = s.muscles[size_t(v.muscle)];
    auto arr = [](const Vec3& p) { return json::array({p.x(), p.y(), p.z()}); };
    json cmd = {{"cmd", "set_muscle"}, {"muscle", m.name}};
    if (!(d.rotation - Mat3::Identity()).isZero(1e-9)) {
      const int link = s.skeleton.find(m.link);
      const Mat3 L = link >= 0 ? Mat3(c.joints()[size_t(link)].linear()) : Mat3::Identity();
      cmd["rotation"] = arr(model::euler_xyz_deg_of(L.transpose() * d.rotation * L * model::euler_xyz_deg(m.rotation), m.rotation));
    } else if (!(d.scale - Vec3::Ones()).isZero(1e-9)) {
      if (m.kind == model::MuscleKind::superquadric) {
        cmd["axes"] = arr(m.shape.axes.cwiseProduct(d.scale));
      } else {  // blobby: uniform only, centres and radii about the muscle's origin
        json keys = json::array();
        for (const auto& k : m.blobby.keys)
          keys.push_back({{"centre", arr(k.centre * d.scale.x())}, {"radius", k.radius * d.scale.x()}, {"weight", k.weight}});
        cmd["keys"] = keys;
      }
    } else {
      return;
    }
    c.command(cmd);
  }

  ui::Handle handle_ = ui::Handle::none;  // the handle being dragged
  ui::Gizmo gizmo_;                       // the handles as they were at the press
  ui::Pixel press_ = ui::Pixel::Zero();
  ui::GizmoDrag drag_;
};

}  // namespace

std::unique_ptr<Tool> make_muscle_handles_tool() { return std::make_unique<MuscleHandlesTool>(); }

}  // namespace leman::app
