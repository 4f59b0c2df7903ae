// Sculpt mode (S): a left drag on the selected muscle is a brush stroke. Each frame the pointer's
// ray hits that muscle only (the skin and the other muscles are not picked); the dabs along the
// surface between the last hit and this one go to a live sculpt session, the muscle is shown
// re-meshed where they changed it, and the skin simulates on over the new shape. The release
// commits the stroke as one `sculpt` command with its path, so it undoes as one step and replays
// from a script.
// The dabs and the re-meshing run on a thread of the stroke's own, so a fast drag does not hold
// up the frame: each frame takes the latest shape it has made.
// Shift inverts the brush (draw <-> carve, inflate <-> deflate, add <-> subtract). Before a
// press, a circle on the surface, facing along its normal, shows the brush.
#include <cmath>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <thread>

#include "app/viewer/tools/tool.h"
#include "core/error.h"
#include "implicit/brush.h"
#include "implicit/chunk_mesh.h"
#include "implicit/sculpt_session.h"

namespace leman::app {
namespace {

// The brush Shift turns it into; itself for the brushes without an opposite.
std::string inverted(const std::string& b) {
  const char* pairs[][2] = {{"draw", "carve"}, {"inflate", "deflate"}, {"add", "subtract"}};
  for (const auto& p : pairs) {
    if (b == p[0]) return p[1];
    if (b == p[1]) return p[0];
  }
  return b;
}

// A stroke's live preview on its own thread: the dabs given to it are applied in order to the
// session, and after each batch the snapshot and the muscle's mesh re-made where it changed are
// handed over. Destroying it stops it (the dabs not yet applied are dropped: the release's
// command makes the stroke from its path).
class StrokeWorker {
 public:
  StrokeWorker(std::unique_ptr<implicit::SculptSession> session, implicit::ChunkedMesh mesh)
      : session_(std::move(session)), mesh_(std::move(mesh)), thread_([this] { loop(); }) {}
  ~StrokeWorker() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_one();
    thread_.join();
  }
  StrokeWorker(const StrokeWorker&) = delete;
  StrokeWorker& operator=(const StrokeWorker&) = delete;

  void add(const std::vector<implicit::Dab>& dabs) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      queue_.insert(queue_.end(), dabs.begin(), dabs.end());
    }
    wake_.notify_one();
  }
  /// The latest shape since the last call, if there is a new one; an error the dabs met goes to
  /// `error` (once).
  bool take(implicit::LevelSet& now, Positions& vertices, Triangles& triangles, std::string& error) {
    std::lock_guard<std::mutex> lock(mutex_);
    error.swap(error_);
    error_.clear();
    if (!fresh_) return false;
    fresh_ = false;
    now = latest_;
    vertices.swap(vertices_);
    triangles.swap(triangles_);
    return true;
  }

 private:
  void loop() {
    std::vector<implicit::Dab> batch;
    Positions v;
    Triangles t;
    while (true) {
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [&] { return stop_ || !queue_.empty(); });
        if (stop_) return;
        batch.swap(queue_);
        queue_.clear();
      }
      try {
        session_->dabs(batch);
        const implicit::LevelSet now = session_->publish();
        mesh_.update(now, session_->take_change());
        mesh_.assemble(v, t);
        std::lock_guard<std::mutex> lock(mutex_);
        latest_ = now;
        vertices_.swap(v);
        triangles_.swap(t);
        fresh_ = true;
      } catch (const Error& err) {
        std::lock_guard<std::mutex> lock(mutex_);
        error_ = err.what();
      } catch (const std::exception& err) {  // out of memory, say: logged, the program goes on
        std::lock_guard<std::mutex> lock(mutex_);
        error_ = std::string("the stroke's preview failed: ") + err.what();
      }
      batch.clear();
    }
  }

  std::unique_ptr<implicit::SculptSession> session_;  // the thread's alone
  implicit::ChunkedMesh mesh_;                         // the thread's alone
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false, fresh_ = false;
  std::vector<implicit::Dab> queue_;
  implicit::LevelSet latest_;
  Positions vertices_;
  Triangles triangles_;
  std::string error_;
  std::thread thread_;  // last: it starts once everything above is made
};

struct SurfaceHit {
  Vec3 world, normal;  // the point and the surface's unit normal there (world)
  Vec3 local;          // the point in the muscle's own frame
};

class SculptTool : public Tool {
 public:
  const char* name() const override { return "sculpt"; }

  bool on_press(Context& c, const PointerEvent& e) override {
    if (!c.view.sculpt.on || e.button != 0 || e.ctrl || e.alt) return false;
    // In sculpt mode a left press is the brush's: off the selected muscle it does nothing (it
    // never selects something else).
    stroke_.reset();
    const auto hit = pick(c);
    if (!hit) return true;
    const model::Rig* rig = c.stage.rig();
    const size_t m = size_t(c.view.muscle);
    auto s = std::make_unique<Stroke>();
    s->muscle = m;
    s->brush = e.shift ? inverted(c.view.sculpt.brush) : c.view.sculpt.brush;
    try {
      s->settings.brush = implicit::parse_brush(s->brush);
      s->settings.falloff = implicit::parse_falloff(c.view.sculpt.falloff);
      s->settings.radius = c.view.sculpt.radius;
      s->settings.strength = c.view.sculpt.strength;
      implicit::Symmetry sym;
      sym.x = c.view.sculpt.x;
      sym.y = c.view.sculpt.y;
      sym.z = c.view.sculpt.z;
      auto session = std::make_unique<implicit::SculptSession>(rig->muscle_sets[m]);
      session->begin_stroke(s->settings, sym);
      s->spacer = std::make_unique<implicit::DabSpacer>(s->settings.spacing * s->settings.radius);
      s->worker = std::make_unique<StrokeWorker>(std::move(session), implicit::ChunkedMesh(rig->muscle_sets[m]));
    } catch (const Error& err) {
      c.log(std::string("sculpt: ") + err.what());
      return true;
    }
    stroke_ = std::move(s);
    extend(c, *hit);
    return true;
  }

  void on_drag(Context& c, double, double) override {
    if (!stroke_) return;
    if (const auto hit = pick(c)) extend(c, *hit);
  }

  void on_frame(Context& c) override {
    if (stroke_) show_latest(c);
  }

  void on_release(Context& c, const PointerEvent&) override {
    if (!stroke_) return;
    const std::unique_ptr<Stroke> s = std::move(stroke_);
    s->worker.reset();  // the preview stops; the command below makes the stroke from its path
    // The path in world coordinates of the document's own posture, as the command reads it.
    const model::Scene& scene = c.scene();
    const auto xf = c.stage.rig()->muscle_transforms(scene.skeleton.forward(scene.pose))[s->muscle];
    json path = json::array();
    for (const Vec3& p : s->local_path) {
      const Vec3 w = xf * p;
      path.push_back({w.x(), w.y(), w.z()});
    }
    json sym = json::array();
    if (c.view.sculpt.x) sym.push_back("x");
    if (c.view.sculpt.y) sym.push_back("y");
    if (c.view.sculpt.z) sym.push_back("z");
    if (c.view.sculpt.mirror) sym.push_back("mirror");
    json cmd = {{"cmd", "sculpt"}, {"muscle", scene.muscles[s->muscle].name}, {"brush", s->brush},
                {"radius", s->settings.radius}, {"strength", s->settings.strength},
                {"falloff", c.view.sculpt.falloff}, {"path", path}};
    if (!sym.empty()) cmd["symmetry"] = sym;
    c.command(cmd);
  }

  void draw_overlay(const Context& c, bool active, bool, std::vector<ui::GizmoLine>& out) const override {
    const SculptBrush& brush = c.view.sculpt;
    if (!brush.on) return;
    const auto hit = pick(c);
    if (!hit) return;
    const Eigen::Vector4f colour = active ? Eigen::Vector4f(1.0f, 0.55f, 0.2f, 1) : Eigen::Vector4f(1, 1, 1, 1);
    brush_circle(hit->world, hit->normal, brush.radius, colour, out);
  }

 private:
  struct Stroke {
    size_t muscle = 0;
    std::string brush;
    implicit::BrushSettings settings;
    std::unique_ptr<StrokeWorker> worker;
    std::unique_ptr<implicit::DabSpacer> spacer;
    std::vector<Vec3> local_path;
    Positions vertices;
    Triangles triangles;
  };

  // The pointer's ray on the selected muscle only, with the surface's normal; nothing when no
  // muscle is selected or the ray misses it.
  static std::optional<SurfaceHit> pick(const Context& c) {
    const int m = c.view.muscle;
    const model::Rig* rig = c.stage.rig();
    if (c.view.selection != Selection::muscle || m < 0 || !rig || size_t(m) >= c.stage.muscle_pick().size() ||
        c.stage.muscle_pick()[size_t(m)] < 0)
      return std::nullopt;
    const Vec3 o = c.view.camera.eye(), d = c.ray(c.input.x, c.input.y);
    const auto hit = c.stage.picker().pick_mesh(c.stage.muscle_pick()[size_t(m)], o, d);
    if (!hit) return std::nullopt;
    // The normal is the level set's gradient there (the muscle's own frame), carried to the
    // world by the muscle's placement (inverse transpose).
    const std::vector<double> acts = c.activations();
    const Aff3 xf = rig->muscle_transforms(c.joints(), &acts)[size_t(m)];
    SurfaceHit h;
    h.world = hit->point;
    h.local = xf.inverse() * hit->point;
    Positions at(1, 3), gradient;
    at.row(0) = h.local.transpose();
    VecX distance;
    rig->muscle_sets[size_t(m)].query(at, distance, gradient);
    h.normal = (xf.linear().inverse().transpose() * Vec3(gradient.row(0).transpose())).normalized();
    if (!h.normal.allFinite()) h.normal = -d.normalized();
    return h;
  }

  // The path reaches `hit`: the dabs on the new stretch applied, the muscle re-meshed where
  // they changed it.
  void extend(Context& c, const SurfaceHit& hit) {
    Stroke& s = *stroke_;
    if (!s.local_path.empty() && s.local_path.back() == hit.local) return;
    s.local_path.push_back(hit.local);
    c.view.sculpt.last = hit.world;
    std::vector<implicit::Dab> dabs;
    s.spacer->extend(hit.local, dabs);
    if (!dabs.empty()) s.worker->add(dabs);
  }

  // The stroke worker's latest shape, if it made a new one: shown re-meshed, and the skin slides
  // over it from the simulation's next step.
  void show_latest(Context& c) {
    Stroke& s = *stroke_;
    implicit::LevelSet now;
    std::string error;
    const bool fresh = s.worker->take(now, s.vertices, s.triangles, error);
    if (!error.empty()) c.log("sculpt: " + error);
    if (!fresh) return;
    c.stage.show_muscle_mesh(s.muscle, s.vertices, s.triangles);
    if (SimWorker* w = c.stage.worker()) w->set_muscle_level_set(s.muscle, now);
  }

  std::unique_ptr<Stroke> stroke_;
};

}  // namespace

std::unique_ptr<Tool> make_sculpt_tool() { return std::make_unique<SculptTool>(); }

}  // namespace leman::app
