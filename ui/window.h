// ui/: drawing and windows - camera, renderer, handles, offscreen context, PNG, the window; uses
// core, and GL, EGL and GLFW live only in this folder (ImGui here and in the modeler's panels).
// The modeler's window: GLFW (OpenGL 3.3 core) with Dear ImGui. Input arrives as InputEvents, from
// the window's callbacks or injected by a script, and both take the same path into ImGui and the
// viewer. GLFW and ImGui stay behind this header.
#pragma once
#include <deque>
#include <string>
#include <vector>

namespace leman::ui {

struct InputEvent {
  enum class Type { mouse_move, mouse_button, scroll, key, text } type = Type::mouse_move;
  double x = 0, y = 0;     ///< mouse_move: window coordinates (pixels, y down); scroll: offsets
  int button = 0;          ///< mouse_button: 0 left, 1 right, 2 middle
  bool press = true;       ///< mouse_button, key: press or release
  int key = 0;             ///< key: GLFW key code
  bool ctrl = false, shift = false, alt = false;  ///< modifiers held with a key or button
  std::string text;        ///< text: UTF-8 characters typed
};

/// Current input state, updated by apply().
struct InputState {
  double x = 0, y = 0;
  bool buttons[3] = {false, false, false};
  bool ctrl = false, shift = false, alt = false;
  bool keys[512] = {};
};

class Window {
 public:
  /// Opens a window of width x height pixels (hidden when `visible` is false) with a 3.3 core
  /// context and ImGui. Throws Error saying what is missing (no display, no GL 3.3).
  Window(int width, int height, const std::string& title, bool visible);
  ~Window();
  Window(const Window&) = delete;
  Window& operator=(const Window&) = delete;

  bool should_close() const;
  void request_close();
  /// Polls the window system; its input is appended to events().
  void poll();
  std::deque<InputEvent>& events() { return events_; }

  /// Starts an ImGui frame with `state` as ImGui's input (the viewer applies events to it first).
  void begin_frame(const InputState& state, double wheel);
  /// Typed characters for ImGui text fields (call before begin_frame).
  void text_input(const std::string& utf8);
  /// True when ImGui wants the mouse / keyboard (a panel is under the pointer or a field is
  /// active), as of the last frame.
  bool ui_wants_mouse() const;
  bool ui_wants_keyboard() const;
  /// Renders ImGui over what was drawn (the frame is then complete in the back buffer).
  void render_ui();
  /// Shows the frame.
  void swap();
  /// The back buffer as RGBA8 rows bottom-to-top (call after render_ui, before swap).
  std::vector<unsigned char> read_rgba() const;
  void framebuffer_size(int& width, int& height) const;
  void set_title(const std::string& title);
  /// Time in seconds since the window opened.
  double time() const;

 private:
  void* window_ = nullptr;  // GLFWwindow
  std::deque<InputEvent> events_;
};

/// Applies one event to an input state (mouse position, buttons, modifiers, keys).
void apply(const InputEvent& e, InputState& state);

}  // namespace leman::ui
