// Ctrl-drag on the skin pulls the vertex under the mouse with a temporary spring while the
// simulation runs; the release lets go. Nothing is committed: the skin is the simulation's.
#include "app/viewer/tools/tool.h"

namespace leman::app {
namespace {

class PullTool : public Tool {
 public:
  const char* name() const override { return "pull skin"; }

  bool on_press(Context& c, const PointerEvent& e) override {
    const Stage& st = c.stage;
    if (e.button != 0 || !e.ctrl || !st.worker() || st.skin_pick() < 0) return false;
    const Vec3 o = c.view.camera.eye(), d = c.ray(c.input.x, c.input.y);
    const auto hit = st.picker().pick(o, d);
    if (!hit || hit->mesh != st.skin_pick()) return false;
    const auto tri = st.rig()->skin.mesh.triangles.row(hit->triangle);
    const double w[3] = {1 - hit->u - hit->v, hit->u, hit->v};
    vertex_ = tri[w[1] > w[0] && w[1] > w[2] ? 1 : w[2] > w[0] ? 2 : 0];
    depth_ = (hit->point - o).dot(c.view_dir());
    return true;
  }

  void on_drag(Context& c, double, double) override {
    if (SimWorker* w = c.stage.worker()) w->drag(vertex_, c.point_at_depth(c.input.x, c.input.y, depth_));
  }

  void on_release(Context& c, const PointerEvent&) override {
    if (SimWorker* w = c.stage.worker()) w->drag(-1, Vec3::Zero());
  }

 private:
  long vertex_ = -1;
  double depth_ = 0;
};

}  // namespace

std::unique_ptr<Tool> make_pull_tool() { return std::make_unique<PullTool>(); }

}  // namespace leman::app
