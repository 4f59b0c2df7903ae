// Headless OpenGL: a surfaceless EGL 3.3 core context (no X server) rendering into a multisampled
// framebuffer that can be read back as RGBA8.
#pragma once
#include <vector>

namespace leman::ui {

class OffscreenContext {
 public:
  /// Creates the EGL context, makes it current on this thread and builds a width x height 4x MSAA
  /// framebuffer (RGBA8 + depth24). Throws Error saying what is missing if EGL or GL 3.3 is not
  /// available or the size is not supported.
  OffscreenContext(int width, int height);
  /// Deletes the framebuffers and the context; an EGL context that was current before (another
  /// OffscreenContext) is current again afterwards. Destroy GL users (Renderer) first.
  ~OffscreenContext();
  OffscreenContext(const OffscreenContext&) = delete;
  OffscreenContext& operator=(const OffscreenContext&) = delete;

  /// Makes the context current and binds the multisampled draw framebuffer with a full viewport.
  void bind();
  /// Resolves the multisampled image and returns width*height*4 bytes, rows bottom-to-top.
  /// Leaves the draw framebuffer bound. Throws Error if GL reports an error.
  std::vector<unsigned char> read_rgba();

  int width() const { return width_; }
  int height() const { return height_; }

 private:
  void create_context();
  void create_framebuffers();
  void release();

  int width_ = 0;
  int height_ = 0;
  void* display_ = nullptr;  // EGLDisplay
  void* context_ = nullptr;  // EGLContext
  unsigned msaa_fbo_ = 0, msaa_color_ = 0, msaa_depth_ = 0;
  unsigned resolve_fbo_ = 0, resolve_color_ = 0;
};

}  // namespace leman::ui
