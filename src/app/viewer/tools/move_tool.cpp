// Shift-drag moves the selected joint or muscle in the view plane, previewed live; the release
// is one set_joint (the offset on its parent) or set_muscle (its position on its link, and a
// spanning muscle's attachments with it).
#include "app/viewer/tools/tool.h"

namespace leman::app {
namespace {

class MoveTool : public Tool {
 public:
  const char* name() const override { return "move"; }

  bool on_press(Context& c, const PointerEvent& e) override {
    if (e.button != 0 || !e.shift || e.ctrl || e.alt) return false;
    const ViewState& v = c.view;
    Vec3 at;
    if (v.selection == Selection::joint && v.joint > 0) {
      at = c.joints()[size_t(v.joint)].translation();
    } else if (v.selection == Selection::muscle && v.muscle >= 0 && c.stage.rig()) {
      const auto xf = c.stage.rig()->muscle_transforms(c.joints());
      if (size_t(v.muscle) >= xf.size()) return false;
      at = xf[size_t(v.muscle)].translation();
    } else {
      return false;  // nothing to move: the drag pans
    }
    depth_ = (at - v.camera.eye()).dot(c.view_dir());
    start_ = c.point_at_depth(c.input.x, c.input.y, depth_);
    delta_.setZero();
    return true;
  }

  void on_drag(Context& c, double, double) override {
    delta_ = c.point_at_depth(c.input.x, c.input.y, depth_) - start_;
  }

  void on_release(Context& c, const PointerEvent&) override { commit(c); }

  void place_muscles(const Context& c, std::vector<Aff3>& xf) const override {
    const int m = c.view.muscle;
    if (c.view.selection == Selection::muscle && m >= 0 && size_t(m) < xf.size()) xf[size_t(m)].pretranslate(delta_);
  }

  void place_joints(const Context& c, std::vector<Iso3>& joints) const override {
    if (c.view.selection != Selection::joint || c.view.joint <= 0) return;
    model::Skeleton sk = c.scene().skeleton;
    auto& jt = sk.joints[size_t(c.view.joint)];
    jt.offset += joints[size_t(jt.parent)].linear().transpose() * delta_;
    joints = sk.forward(c.pose());
  }

 private:
  // The drag as one command: the world move taken into the frame the offset lives in.
  void commit(Context& c) {
    const Vec3 d = delta_;
    delta_.setZero();
    if (d.norm() < 1e-6) return;
    const model::Scene& s = c.scene();
    const ViewState& v = c.view;
    const auto joints = c.joints();
    auto local = [&](const std::string& joint, const Vec3& p) {
      const int j = s.skeleton.find(joint);
      return j >= 0 ? Vec3(p + joints[size_t(j)].linear().transpose() * d) : p;
    };
    auto arr = [](const Vec3& p) { return json::array({p.x(), p.y(), p.z()}); };
    if (v.selection == Selection::joint && v.joint > 0) {
      const auto& jt = s.skeleton.joints[size_t(v.joint)];
      const std::string parent = s.skeleton.joints[size_t(jt.parent)].name;
      c.command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"offset", arr(local(parent, jt.offset))}});
    } else if (v.selection == Selection::muscle && v.muscle >= 0) {
      const auto& m = s.muscles[size_t(v.muscle)];
      json cmd = {{"cmd", "set_muscle"}, {"muscle", m.name}, {"position", arr(local(m.link, m.position))}};
      if (m.span)  // a spanning muscle follows its attachments: move both
        cmd["span"] = {{"origin", arr(local(m.link, m.span->origin))},
                       {"insertion_link", m.span->insertion_link},
                       {"insertion", arr(local(m.span->insertion_link, m.span->insertion))},
                       {"activation", m.span->activation}};
      c.command(cmd);
    }
  }

  double depth_ = 0;
  Vec3 start_ = Vec3::Zero(), delta_ = Vec3::Zero();  // world
};

}  // namespace

std::unique_ptr<Tool> make_move_tool() { return std::make_unique<MoveTool>(); }

}  // namespace leman::app
