#include "app/viewer/input.h"

#include <algorithm>
#include <cmath>

#include "app/viewer/actions.h"

namespace leman::app {

using ui::InputEvent;

void Input::process(Context& c, ui::InputState& state, EventRecorder& recorder) {
  auto& q = c.window.events();
  wheel_ = 0;
  while (!q.empty()) {
    const InputEvent e = q.front();
    q.pop_front();
    recorder.record(e, c.view.frame);
    const ui::InputState before = state;
    ui::apply(e, state);
    if (e.type == InputEvent::Type::text) c.window.text_input(e.text);
    if (e.type == InputEvent::Type::scroll) wheel_ += e.y;
    handle(c, e, before);
  }
  if (active_) active_->on_frame(c);
}

void Input::shortcut(Context& c, const InputEvent& e) {
  const bool ctrl = e.ctrl || c.input.ctrl;
  Session& s = c.session;
  if (ctrl && e.key == 'Z') e.shift ? s.redo() : s.undo();
  else if (ctrl && e.key == 'Y') s.redo();
  else if (ctrl && e.key == 'S') s.save();
  else if (ctrl && e.key == 'O') c.view.dialogs.open = true;
  else if (ctrl && e.key == 'E') c.view.dialogs.export_glb = true;
  else if (e.key == 32) toggle_play(c);
  else if (e.key == 'F') frame_selection(c);
  else if (e.key == 'W') c.view.show.wireframe = !c.view.show.wireframe;
  else if (e.key == 'K') add_key(c);
  else if (e.key == 'P') {
    c.view.simulate = !c.view.simulate;
    if (c.stage.worker()) c.stage.worker()->set_running(c.view.simulate);
  } else if (e.key == 261) {
    delete_selection(c);
  } else if (e.key == 'S') {
    c.view.sculpt.on = !c.view.sculpt.on;
    if (c.view.sculpt.on) c.view.paint.on = false;
  } else if (e.key == 'B') {
    c.view.paint.on = !c.view.paint.on;
    if (c.view.paint.on) c.view.sculpt.on = false;
  } else if (e.key == 91 || e.key == 93) {  // [ and ]: the active brush's radius, 20 % a step
    const double f = e.key == 93 ? 1.2 : 1 / 1.2;
    if (c.view.paint.on) c.view.paint.radius = std::clamp(c.view.paint.radius * f, 0.002, 0.5);
    else c.view.sculpt.radius = std::clamp(c.view.sculpt.radius * f, 0.002, 0.2);
  }
}

void Input::handle(Context& c, const InputEvent& e, const ui::InputState& before) {
  const bool ui_mouse = c.window.ui_wants_mouse();
  if (e.type == InputEvent::Type::key && e.press && !c.window.ui_wants_keyboard()) shortcut(c, e);
  // Zoom stays within a range where the view and pick rays are well defined.
  if (e.type == InputEvent::Type::scroll && !ui_mouse)
    c.view.camera.distance = std::clamp(c.view.camera.distance * std::pow(0.9, e.y), 1e-4, 1e9);
  const PointerEvent p{e.button, e.shift, e.ctrl, e.alt, c.input.x, c.input.y};
  if (e.type == InputEvent::Type::mouse_button && e.press && !ui_mouse) {
    active_ = nullptr;
    for (auto& t : tools_)
      if (t->on_press(c, p)) {
        active_ = t.get();
        break;
      }
  }
  if (e.type == InputEvent::Type::mouse_move && active_) active_->on_drag(c, e.x - before.x, e.y - before.y);
  if (e.type == InputEvent::Type::mouse_button && !e.press && active_) {
    Tool* t = active_;
    active_ = nullptr;
    t->on_release(c, p);
  }
}

}  // namespace leman::app
