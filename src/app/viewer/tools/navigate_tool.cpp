// The camera and the selection: a left drag orbits, a right, middle or Shift-left drag pans, and
// a left click (the mouse moved at most 3 pixels) selects what is under it. Takes every press
// the tools before it leave.
#include <algorithm>
#include <cmath>

#include "app/viewer/actions.h"
#include "app/viewer/tools/tool.h"

namespace leman::app {
namespace {

class NavigateTool : public Tool {
 public:
  const char* name() const override { return "navigate"; }

  bool on_press(Context& c, const PointerEvent& e) override {
    pan_ = e.button == 1 || e.button == 2 || (e.button == 0 && e.shift);
    press_x_ = c.input.x;
    press_y_ = c.input.y;
    return true;
  }

  void on_drag(Context& c, double dx, double dy) override {
    ui::Camera& cam = c.view.camera;
    if (!pan_ && moved(c) > 3) {
      cam.yaw_deg -= 0.4 * dx;
      cam.pitch_deg = std::clamp(cam.pitch_deg + 0.4 * dy, -89.0, 89.0);
    } else if (pan_) {
      const Mat4 v = cam.view();
      const Vec3 right = v.block<1, 3>(0, 0).transpose(), up = v.block<1, 3>(1, 0).transpose();
      const double k = cam.distance * 0.0015;
      cam.target += (-dx * right + dy * up) * k;
    }
  }

  void on_release(Context& c, const PointerEvent& e) override {
    if (!pan_ && e.button == 0 && moved(c) <= 3) pick(c, c.input.x, c.input.y);
  }

 private:
  double moved(const Context& c) const { return std::abs(c.input.x - press_x_) + std::abs(c.input.y - press_y_); }
  bool pan_ = false;
  double press_x_ = 0, press_y_ = 0;
};

}  // namespace

std::unique_ptr<Tool> make_navigate_tool() { return std::make_unique<NavigateTool>(); }

}  // namespace leman::app
