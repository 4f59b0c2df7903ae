// Skin paint mode (B): a left drag on the skin is a paint stroke on its fat or its tissue. Each
// frame the pointer's ray picks the skin (a press elsewhere does nothing), and the point under it
// is carried to the rest pose through the hit triangle, where paint strokes live; the release
// commits the path as one `paint_fat` or `paint_tissue` command (one undo step, replayable), with
// the panel's radius, amount, falloff and mirror planes. Shift swaps add and subtract. Before a
// press, a circle on the skin, facing along its normal, shows the brush.
#include <cmath>
#include <memory>

#include "app/viewer/tools/tool.h"

namespace leman::app {
namespace {

struct SkinHit {
  Vec3 world, normal;  // on the skin as it is drawn now
  Vec3 rest;           // the same surface point at rest
};

class PaintTool : public Tool {
 public:
  const char* name() const override { return "paint skin"; }

  bool on_press(Context& c, const PointerEvent& e) override {
    if (!c.view.paint.on || e.button != 0 || e.ctrl || e.alt) return false;
    // In paint mode a left press is the brush's: off the skin it does nothing (it never selects).
    path_.clear();
    const auto hit = pick(c);
    if (!hit) return true;
    const PaintBrush& b = c.view.paint;
    mode_ = b.mode;
    if (e.shift) mode_ = mode_ == "add" ? "subtract" : mode_ == "subtract" ? "add" : mode_;
    extend(c, *hit);
    return true;
  }

  void on_drag(Context& c, double, double) override {
    if (path_.empty()) return;
    if (const auto hit = pick(c)) extend(c, *hit);
  }

  void on_release(Context& c, const PointerEvent&) override {
    if (path_.empty()) return;
    const PaintBrush& b = c.view.paint;
    json path = json::array();
    for (const Vec3& p : path_) path.push_back({p.x(), p.y(), p.z()});
    const bool fat = b.target == "fat";
    const double amount = mode_ == "smooth" ? b.smooth : fat ? b.fat : b.tissue;
    json cmd = {{"cmd", fat ? "paint_fat" : "paint_tissue"}, {"mode", mode_}, {"path", path},
                {"radius", b.radius}, {"amount", amount}, {"falloff", b.falloff}};
    json sym = json::array();
    if (b.x) sym.push_back("x");
    if (b.y) sym.push_back("y");
    if (b.z) sym.push_back("z");
    if (!sym.empty()) cmd["symmetry"] = sym;
    c.view.paint.last = path_.front();
    path_.clear();
    c.command(cmd);
  }

  void draw_overlay(const Context& c, bool active, bool, std::vector<ui::GizmoLine>& out) const override {
    const PaintBrush& brush = c.view.paint;
    if (!brush.on) return;
    const auto hit = pick(c);
    if (!hit) return;
    const Eigen::Vector4f colour = active ? Eigen::Vector4f(0.3f, 0.85f, 1.0f, 1) : Eigen::Vector4f(0.75f, 0.95f, 1, 1);
    brush_circle(hit->world, hit->normal, brush.radius, colour, out);
  }

 private:
  // The pointer's ray on the skin only (when it is shown), with the hit triangle's normal and
  // the point at rest.
  static std::optional<SkinHit> pick(const Context& c) {
    const Stage& st = c.stage;
    const model::Rig* rig = st.rig();
    if (!c.view.show.skin || !rig || st.skin_pick() < 0) return std::nullopt;
    const Vec3 o = c.view.camera.eye(), d = c.ray(c.input.x, c.input.y);
    // The skin is the outermost layer: nothing shown lies in front of it but itself.
    const auto hit = st.picker().pick(o, d);
    const Triangles& f = rig->skin.mesh.triangles;
    const Positions& now = st.skin();
    if (!hit || hit->mesh != st.skin_pick() || hit->triangle < 0 || hit->triangle >= f.rows() || now.rows() != rig->skin.mesh.vertices.rows())
      return std::nullopt;
    const auto tri = f.row(hit->triangle);
    const double w[3] = {1 - hit->u - hit->v, hit->u, hit->v};
    SkinHit h;
    h.world = hit->point;
    h.rest = Vec3::Zero();
    for (int k = 0; k < 3; ++k) h.rest += w[k] * Vec3(rig->skin.mesh.vertices.row(tri[k]));
    const Vec3 a = now.row(tri[0]), b = now.row(tri[1]), cc = now.row(tri[2]);
    h.normal = (b - a).cross(cc - a).normalized();
    if (!h.normal.allFinite()) h.normal = -d.normalized();
    if (h.normal.dot(d) > 0) h.normal = -h.normal;  // facing the eye
    return h;
  }

  // The path reaches `hit`: a point at least a tenth of the radius from the last (at most the
  // command's 10 000 points).
  void extend(Context& c, const SkinHit& hit) {
    const double step = 0.1 * c.view.paint.radius;
    if (!path_.empty() && (path_.back() - hit.rest).norm() < step) return;
    if (path_.size() >= 10000) return;
    path_.push_back(hit.rest);
  }

  std::string mode_ = "add";
  std::vector<Vec3> path_;
};

}  // namespace

std::unique_ptr<Tool> make_paint_tool() { return std::make_unique<PaintTool>(); }

}  // namespace leman::app
