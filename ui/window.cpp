#include "ui/window.h"

#define GL_GLEXT_PROTOTYPES
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>

#include <cstdlib>
#include <cstring>

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define LEMAN_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define LEMAN_ASAN 1
#endif
#ifdef LEMAN_ASAN
#include <dlfcn.h>
#include <link.h>
#endif

#include "core/error.h"

namespace leman::ui {
namespace {

// Under AddressSanitizer: the GL driver that the context just loaded (Mesa's) stays loaded until
// the process ends, so that LeakSanitizer, which runs after the driver would have been unloaded,
// can still name it - and its leaks are suppressed by name (tests/sanitizer/lsan.supp).
void keep_gl_driver_loaded() {
#ifdef LEMAN_ASAN
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void*) {
        const char* name = info->dlpi_name;
        if (name && (std::strstr(name, "_dri.so") || std::strstr(name, "GLX_mesa") || std::strstr(name, "gallium") ||
                     std::strstr(name, "libLLVM")))
          dlopen(name, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
        return 0;
      },
      nullptr);
#endif
}

}  // namespace

namespace {

Window* owner(GLFWwindow* w) { return static_cast<Window*>(glfwGetWindowUserPointer(w)); }

// Multisampling costs a software rasteriser (Mesa llvmpipe, as under Xvfb) most of its frame rate;
// LEMAN_MSAA=N asks for N samples (default 0).
int samples_hint() {
  const char* v = std::getenv("LEMAN_MSAA");
  return v ? std::atoi(v) : 0;
}

void push(GLFWwindow* w, const InputEvent& e) { owner(w)->events().push_back(e); }

void mods_of(int mods, InputEvent& e) {
  e.ctrl = mods & GLFW_MOD_CONTROL;
  e.shift = mods & GLFW_MOD_SHIFT;
  e.alt = mods & GLFW_MOD_ALT;
}

}  // namespace

void apply(const InputEvent& e, InputState& s) {
  switch (e.type) {
    case InputEvent::Type::mouse_move:
      s.x = e.x;
      s.y = e.y;
      break;
    case InputEvent::Type::mouse_button:
      if (e.button >= 0 && e.button < 3) s.buttons[e.button] = e.press;
      s.ctrl = e.ctrl;
      s.shift = e.shift;
      s.alt = e.alt;
      break;
    case InputEvent::Type::key: {
      if (e.key >= 0 && e.key < 512) s.keys[e.key] = e.press;
      // A modifier key sets its own state (its release carries the modifier bit on X11); any
      // other key carries the modifiers held with it.
      const bool is_ctrl = e.key == GLFW_KEY_LEFT_CONTROL || e.key == GLFW_KEY_RIGHT_CONTROL;
      const bool is_shift = e.key == GLFW_KEY_LEFT_SHIFT || e.key == GLFW_KEY_RIGHT_SHIFT;
      const bool is_alt = e.key == GLFW_KEY_LEFT_ALT || e.key == GLFW_KEY_RIGHT_ALT;
      if (is_ctrl) s.ctrl = e.press;
      else if (is_shift) s.shift = e.press;
      else if (is_alt) s.alt = e.press;
      else {
        s.ctrl = e.ctrl;
        s.shift = e.shift;
        s.alt = e.alt;
      }
      break;
    }
    case InputEvent::Type::text:
      // Characters arrive without Ctrl or Alt (ImGui drops characters typed with them).
      s.ctrl = false;
      s.alt = false;
      break;
    default:
      break;
  }
}

Window::Window(int width, int height, const std::string& title, bool visible) {
  glfwSetErrorCallback(nullptr);
  if (!glfwInit())
    throw Error("the window system is not available (no display: run under a desktop or xvfb-run)");
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_VISIBLE, visible ? GLFW_TRUE : GLFW_FALSE);
  glfwWindowHint(GLFW_SAMPLES, samples_hint());
  GLFWwindow* w = glfwCreateWindow(width, height, title.c_str(), nullptr, nullptr);
  if (!w) {
    glfwTerminate();
    throw Error("cannot open a window with an OpenGL 3.3 core context");
  }
  window_ = w;
  glfwSetWindowUserPointer(w, this);
  glfwMakeContextCurrent(w);
  keep_gl_driver_loaded();
  glfwSwapInterval(1);
  glfwSetCursorPosCallback(w, [](GLFWwindow* win, double x, double y) {
    InputEvent e;
    e.type = InputEvent::Type::mouse_move;
    e.x = x;
    e.y = y;
    push(win, e);
  });
  glfwSetMouseButtonCallback(w, [](GLFWwindow* win, int button, int action, int mods) {
    InputEvent e;
    e.type = InputEvent::Type::mouse_button;
    e.button = button == GLFW_MOUSE_BUTTON_RIGHT ? 1 : button == GLFW_MOUSE_BUTTON_MIDDLE ? 2 : 0;
    e.press = action == GLFW_PRESS;
    mods_of(mods, e);
    push(win, e);
  });
  glfwSetScrollCallback(w, [](GLFWwindow* win, double dx, double dy) {
    InputEvent e;
    e.type = InputEvent::Type::scroll;
    e.x = dx;
    e.y = dy;
    push(win, e);
  });
  glfwSetKeyCallback(w, [](GLFWwindow* win, int key, int, int action, int mods) {
    if (action == GLFW_REPEAT || key < 0) return;
    InputEvent e;
    e.type = InputEvent::Type::key;
    e.key = key;
    e.press = action == GLFW_PRESS;
    mods_of(mods, e);
    push(win, e);
  });
  glfwSetCharCallback(w, [](GLFWwindow* win, unsigned c) {
    InputEvent e;
    e.type = InputEvent::Type::text;
    if (c < 0x80) {
      e.text = std::string(1, char(c));
    } else if (c < 0x800) {
      e.text = {char(0xC0 | (c >> 6)), char(0x80 | (c & 0x3F))};
    } else {
      e.text = {char(0xE0 | (c >> 12)), char(0x80 | ((c >> 6) & 0x3F)), char(0x80 | (c & 0x3F))};
    }
    push(win, e);
  });
  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // the layout is the program's, not a file's
  ImGui::StyleColorsDark();
  // Our own callbacks feed ImGui (so scripted input takes the same path as real input).
  ImGui_ImplGlfw_InitForOpenGL(w, false);
  ImGui_ImplOpenGL3_Init("#version 330");
}

Window::~Window() {
  ImGui_ImplOpenGL3_Shutdown();
  ImGui_ImplGlfw_Shutdown();
  ImGui::DestroyContext();
  glfwDestroyWindow(static_cast<GLFWwindow*>(window_));
  glfwTerminate();
}

bool Window::should_close() const { return glfwWindowShouldClose(static_cast<GLFWwindow*>(window_)); }
void Window::request_close() { glfwSetWindowShouldClose(static_cast<GLFWwindow*>(window_), GLFW_TRUE); }
void Window::poll() { glfwPollEvents(); }
double Window::time() const { return glfwGetTime(); }
void Window::set_title(const std::string& t) { glfwSetWindowTitle(static_cast<GLFWwindow*>(window_), t.c_str()); }

void Window::framebuffer_size(int& width, int& height) const {
  glfwGetFramebufferSize(static_cast<GLFWwindow*>(window_), &width, &height);
}

void Window::begin_frame(const InputState& s, double wheel) {
  ImGui_ImplOpenGL3_NewFrame();
  ImGui_ImplGlfw_NewFrame();
  // The backend polled the real pointer; the viewer's state (real or scripted) wins.
  ImGuiIO& io = ImGui::GetIO();
  io.MousePos = ImVec2(float(s.x), float(s.y));
  for (int b = 0; b < 3; ++b) io.MouseDown[b] = s.buttons[b];
  io.MouseWheel = float(wheel);
  io.KeyCtrl = s.ctrl;
  io.KeyShift = s.shift;
  io.KeyAlt = s.alt;
  for (int k = 0; k < 512; ++k) io.KeysDown[k] = s.keys[k];
  ImGui::NewFrame();
}

void Window::text_input(const std::string& utf8) { ImGui::GetIO().AddInputCharactersUTF8(utf8.c_str()); }
bool Window::ui_wants_mouse() const { return ImGui::GetIO().WantCaptureMouse; }
bool Window::ui_wants_keyboard() const { return ImGui::GetIO().WantCaptureKeyboard; }

void Window::render_ui() {
  ImGui::Render();
  ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
}

void Window::swap() { glfwSwapBuffers(static_cast<GLFWwindow*>(window_)); }

std::vector<unsigned char> Window::read_rgba() const {
  int w = 0, h = 0;
  framebuffer_size(w, h);
  std::vector<unsigned char> rgba(size_t(w) * size_t(h) * 4);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadBuffer(GL_BACK);
  glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  return rgba;
}

}  // namespace leman::ui
