// Alt-drag moves the selected joint by inverse kinematics (damped least squares over its chain,
// within the limits), previewed live; the release is one set_pose.
#include "app/viewer/actions.h"
#include "app/viewer/tools/tool.h"
#include "rig/ik.h"

namespace leman::app {
namespace {

class IkTool : public Tool {
 public:
  const char* name() const override { return "inverse kinematics"; }

  bool on_press(Context& c, const PointerEvent& e) override {
    // Ctrl with a simulated skin is the skin pull's, even where it misses the skin.
    const bool pull = e.ctrl && c.stage.worker() && c.stage.skin_pick() >= 0;
    if (e.button != 0 || !e.alt || pull || c.view.joint <= 0) return false;
    c.view.preview_pose = c.pose();
    depth_ = (c.joints()[size_t(c.view.joint)].translation() - c.view.camera.eye()).dot(c.view_dir());
    return true;
  }

  void on_drag(Context& c, double, double) override {
    if (!c.view.preview_pose) return;
    model::solve_ik(c.scene().skeleton, *c.view.preview_pose, c.view.joint,
                    c.point_at_depth(c.input.x, c.input.y, depth_));
  }

  void on_release(Context& c, const PointerEvent&) override {
    if (!c.view.preview_pose) return;
    const model::Pose p = *c.view.preview_pose;
    c.view.preview_pose.reset();
    commit_pose(c, p);
  }

 private:
  double depth_ = 0;
};

}  // namespace

std::unique_ptr<Tool> make_ik_tool() { return std::make_unique<IkTool>(); }

}  // namespace leman::app
