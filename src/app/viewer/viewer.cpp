// The modeler's window and its frame: input, the active tool, commands, the simulation's
// snapshot, drawing, panels. Everything it shows comes from the session (the document), the
// stage (what the document builds) and the view state; see the other files of this folder.
#include "app/viewer/viewer.h"

#include <algorithm>
#include <cstdio>
#include <memory>

#include "app/viewer/actions.h"
#include "app/viewer/context.h"
#include "app/viewer/event_player.h"
#include "app/viewer/input.h"
#include "app/viewer/panels/panels.h"
#include "app/viewer/scene_draw.h"
#include "app/viewer/session.h"
#include "app/viewer/socket.h"
#include "app/viewer/stage.h"
#include "core/error.h"
#include "ui/png.h"
#include "ui/renderer.h"
#include "ui/window.h"

namespace leman::app {
namespace {

class Viewer {
 public:
  explicit Viewer(const ViewOptions& opt)
      : opt_(opt),
        window_(opt.width, opt.height, "LEMAN", true),
        session_(opt.scene),
        stage_([this](const std::string& line) { session_.log(line); }),
        ctx_(session_, stage_, view_, window_, input_state_) {
    if (!opt.script.empty()) player_ = EventPlayer(opt.script);
    if (!opt.record.empty()) recorder_ = EventRecorder(opt.record);
    if (session_.take_recovery_offer()) view_.dialogs.recovery = true;
    renderer_ = std::make_unique<ui::Renderer>();
    if (!opt.listen.empty()) {
      ListenLimits limits;
      limits.idle_seconds = opt.listen_idle_seconds;
      socket_ = std::make_unique<SocketServer>(opt.listen, limits);
      session_.log("listening on " + opt.listen);
    }
    // After every change of the document: rebuild what depends on it.
    session_.on_change = [this] {
      stage_.sync(session_.scene(), ctx_.joints(), ctx_.activations(), view_.simulate);
      view_.clamp_selection(session_.scene());
    };
    stage_.rebuild(session_.scene(), ctx_.joints(), ctx_.activations(), view_.simulate);
    frame_all(ctx_);
    session_.log("opened " + (opt.scene.empty() ? std::string("a new scene") : opt.scene));
  }

  int run() {
    const double started = window_.time();
    while (!window_.should_close())
      if (!frame()) break;
    if (!opt_.screenshot.empty() && !opt_.exit_after_script) {
      draw();
      screenshot(opt_.screenshot);
      window_.swap();
    }
    const double seconds = window_.time() - started;
    std::fprintf(stderr, "leman view: %ld frames in %.2f s (%.1f frames/s), %ld simulation steps (%.1f steps/s)\n",
                 view_.frame, seconds, double(view_.frame) / std::max(seconds, 1e-9), stage_.steps(),
                 double(stage_.steps()) / std::max(seconds, 1e-9));
    session_.stop_job();
    stage_.stop_sim();
    session_.close();
    return session_.failed_commands() > 0 && player_.has_script() ? 1 : 0;
  }

 private:
  // One frame; false after the script's last frame when the window should then close.
  bool frame() {
    const double start = window_.time();
    if (view_.frame > 0) view_.add_frame_interval(start - last_start_);
    last_start_ = start;
    window_.poll();
    session_.finish_job();                                // a refine or an export that ended
    if (!session_.busy()) player_.feed(ctx_, screenshot_);  // the event file's next step
    if (socket_) socket_->serve(ctx_, screenshot_);       // other processes' messages
    input_.process(ctx_, input_state_, recorder_);         // input -> the active tool -> commands
    advance_clock();
    follow_simulation();                                   // the skin's snapshot, the placed muscles
    draw();                                                // the scene, then the panels
    session_.autosave_every(window_.time(), opt_.autosave_seconds);
    const bool last = player_.done() && opt_.exit_after_script;
    if (last && !opt_.screenshot.empty()) screenshot(opt_.screenshot);
    if (!screenshot_.empty()) {
      screenshot(screenshot_);
      screenshot_.clear();
    }
    window_.swap();
    ++view_.frame;
    return !last;
  }

  void advance_clock() {
    const model::Scene& s = session_.scene();
    const double duration = s.animation.duration();
    if (view_.playing && duration > 0) {
      view_.time += 1.0 / s.simulation.fps;
      if (view_.time > duration) view_.time = 0;
    }
  }

  // The simulation moves toward the posture shown and gives its latest skin; the muscles are
  // placed once for the picker and the drawing (with the dragging tool's preview).
  void follow_simulation() {
    stage_.follow(ctx_.joints(), ctx_.activations(), view_.simulate);
    stage_.place_muscles(placed_muscles(ctx_, input_.active()));
  }

  void draw() {
    int w = 0, h = 0;
    window_.framebuffer_size(w, h);
    try {
      renderer_->draw(scene_view(ctx_, input_.tools(), input_.active()), view_.camera, w, h);
    } catch (const Error& e) {
      session_.log(std::string("error: ") + e.what());
    }
    window_.begin_frame(input_state_, input_.wheel());
    draw_panels(ctx_);
    if (!ctx_.deferred.is_null()) {
      const json cmd = std::move(ctx_.deferred);
      ctx_.deferred = nullptr;
      ctx_.command(cmd);
    }
    window_.render_ui();
  }

  void screenshot(const std::string& path) {
    int w = 0, h = 0;
    window_.framebuffer_size(w, h);
    try {
      ui::write_png(path, w, h, window_.read_rgba());
      session_.log("screenshot " + path);
    } catch (const Error& e) {
      session_.log(std::string("error: ") + e.what());
    }
  }

  ViewOptions opt_;
  ui::Window window_;
  Session session_;
  Stage stage_;
  ViewState view_;
  ui::InputState input_state_;
  Context ctx_;
  Input input_;
  EventPlayer player_;
  EventRecorder recorder_;
  std::unique_ptr<SocketServer> socket_;
  std::unique_ptr<ui::Renderer> renderer_;
  double last_start_ = 0;  // window time at the start of the last frame
  std::string screenshot_;  // asked for by the script or a message: taken at the end of the frame
};

}  // namespace

int run_viewer(const ViewOptions& opt) {
  Viewer v(opt);
  return v.run();
}

}  // namespace leman::app
