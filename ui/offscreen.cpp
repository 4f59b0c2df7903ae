// Surfaceless EGL (EGL_MESA_platform_surfaceless) context and MSAA framebuffer objects. GL entry
// points come straight from glvnd's libOpenGL, so no loader is needed.
#include "ui/offscreen.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#define GL_GLEXT_PROTOTYPES
#include <GL/gl.h>
#include <GL/glext.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <string>

#include "core/error.h"

namespace leman::ui {
namespace {

constexpr int kSamples = 4;

std::string hex(unsigned code) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%04x", code);
  return buf;
}

void egl_check(bool ok, const std::string& what) {
  check(ok, "offscreen rendering: " + what + " failed (EGL error " + hex(unsigned(eglGetError())) +
                "); headless rendering needs Mesa's EGL (libegl-mesa0, libgl1-mesa-dri)");
}

void gl_check(const std::string& what) {
  const GLenum err = glGetError();
  while (glGetError() != GL_NO_ERROR) {
  }
  check(err == GL_NO_ERROR, "offscreen rendering: " + what + " failed (GL error " + hex(err) + ")");
}

bool has_extension(const char* list, const char* name) {
  if (!list) return false;
  const size_t n = std::strlen(name);
  for (const char* p = std::strstr(list, name); p; p = std::strstr(p + n, name)) {
    if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return true;
  }
  return false;
}

}  // namespace

OffscreenContext::OffscreenContext(int width, int height) : width_(width), height_(height) {
  check(width > 0 && height > 0, "offscreen rendering: invalid image size " +
                                     std::to_string(width) + "x" + std::to_string(height));
  try {
    create_context();
    create_framebuffers();
  } catch (...) {
    release();
    throw;
  }
}

OffscreenContext::~OffscreenContext() { release(); }

void OffscreenContext::create_context() {
  const char* client_ext = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  check(has_extension(client_ext, "EGL_MESA_platform_surfaceless"),
        "offscreen rendering: EGL has no EGL_MESA_platform_surfaceless (install Mesa's EGL: "
        "libegl-mesa0)");
  auto get_platform_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(
      eglGetProcAddress("eglGetPlatformDisplayEXT"));
  check(get_platform_display != nullptr,
        "offscreen rendering: EGL has no eglGetPlatformDisplayEXT");
  EGLDisplay dpy =
      get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  egl_check(dpy != EGL_NO_DISPLAY, "eglGetPlatformDisplayEXT(surfaceless)");
  EGLint major = 0, minor = 0;
  egl_check(eglInitialize(dpy, &major, &minor), "eglInitialize");
  display_ = dpy;

  const EGLint config_attribs[] = {EGL_SURFACE_TYPE,
                                   EGL_PBUFFER_BIT,
                                   EGL_RENDERABLE_TYPE,
                                   EGL_OPENGL_BIT,
                                   EGL_RED_SIZE,
                                   8,
                                   EGL_GREEN_SIZE,
                                   8,
                                   EGL_BLUE_SIZE,
                                   8,
                                   EGL_ALPHA_SIZE,
                                   8,
                                   EGL_NONE};
  EGLConfig config = nullptr;
  EGLint count = 0;
  egl_check(eglChooseConfig(dpy, config_attribs, &config, 1, &count) && count > 0,
            "eglChooseConfig(pbuffer, OpenGL)");
  egl_check(eglBindAPI(EGL_OPENGL_API), "eglBindAPI(OpenGL)");
  const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION,
                                    3,
                                    EGL_CONTEXT_MINOR_VERSION,
                                    3,
                                    EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                    EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                    EGL_NONE};
  EGLContext ctx = eglCreateContext(dpy, config, EGL_NO_CONTEXT, context_attribs);
  egl_check(ctx != EGL_NO_CONTEXT, "eglCreateContext(OpenGL 3.3 core)");
  context_ = ctx;
  egl_check(eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, ctx),
            "eglMakeCurrent(surfaceless)");
  const char* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  check(version != nullptr, "offscreen rendering: the GL context answers no GL_VERSION");
}

void OffscreenContext::create_framebuffers() {
  GLint max_size = 0, max_samples = 0;
  glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &max_size);
  glGetIntegerv(GL_MAX_SAMPLES, &max_samples);
  check(width_ <= max_size && height_ <= max_size,
        "offscreen rendering: image size " + std::to_string(width_) + "x" +
            std::to_string(height_) + " exceeds the GL limit of " + std::to_string(max_size));
  const GLsizei samples = std::min<GLint>(kSamples, std::max<GLint>(max_samples, 0));

  glGenRenderbuffers(1, &msaa_color_);
  glBindRenderbuffer(GL_RENDERBUFFER, msaa_color_);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_RGBA8, width_, height_);
  glGenRenderbuffers(1, &msaa_depth_);
  glBindRenderbuffer(GL_RENDERBUFFER, msaa_depth_);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_DEPTH_COMPONENT24, width_, height_);
  glGenFramebuffers(1, &msaa_fbo_);
  glBindFramebuffer(GL_FRAMEBUFFER, msaa_fbo_);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, msaa_color_);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, msaa_depth_);
  check(glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE,
        "offscreen rendering: the multisampled framebuffer is incomplete");

  glGenRenderbuffers(1, &resolve_color_);
  glBindRenderbuffer(GL_RENDERBUFFER, resolve_color_);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width_, height_);
  glGenFramebuffers(1, &resolve_fbo_);
  glBindFramebuffer(GL_FRAMEBUFFER, resolve_fbo_);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, resolve_color_);
  check(glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE,
        "offscreen rendering: the resolve framebuffer is incomplete");
  glBindRenderbuffer(GL_RENDERBUFFER, 0);
  gl_check("creating the framebuffers");
  bind();
}

void OffscreenContext::bind() {
  egl_check(eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_),
            "eglMakeCurrent(surfaceless)");
  glBindFramebuffer(GL_FRAMEBUFFER, msaa_fbo_);
  glViewport(0, 0, width_, height_);
}

std::vector<unsigned char> OffscreenContext::read_rgba() {
  egl_check(eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_),
            "eglMakeCurrent(surfaceless)");
  glBindFramebuffer(GL_READ_FRAMEBUFFER, msaa_fbo_);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, resolve_fbo_);
  glBlitFramebuffer(0, 0, width_, height_, 0, 0, width_, height_, GL_COLOR_BUFFER_BIT, GL_NEAREST);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, resolve_fbo_);
  std::vector<unsigned char> rgba(size_t(width_) * size_t(height_) * 4);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width_, height_, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  glBindFramebuffer(GL_FRAMEBUFFER, msaa_fbo_);
  gl_check("reading the framebuffer back");
  return rgba;
}

void OffscreenContext::release() {
  if (!display_) return;
  // Whatever EGL context was current before (another OffscreenContext) is current again after.
  const EGLContext previous = eglGetCurrentContext();
  const EGLDisplay previous_display = eglGetCurrentDisplay();
  const EGLSurface previous_draw = eglGetCurrentSurface(EGL_DRAW);
  const EGLSurface previous_read = eglGetCurrentSurface(EGL_READ);
  if (context_ && eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_)) {
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    const GLuint fbos[] = {msaa_fbo_, resolve_fbo_};
    const GLuint rbos[] = {msaa_color_, msaa_depth_, resolve_color_};
    glDeleteFramebuffers(2, fbos);
    glDeleteRenderbuffers(3, rbos);
  }
  eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  if (context_) eglDestroyContext(display_, context_);
  // The display is shared by every context in the process and is never terminated: eglTerminate
  // would pull it from under other live contexts, and Mesa leaks driver memory on terminate.
  if (previous != EGL_NO_CONTEXT && previous != context_) {
    eglMakeCurrent(previous_display, previous_draw, previous_read, previous);
  } else {
    eglReleaseThread();
  }
  display_ = nullptr;
  context_ = nullptr;
}

}  // namespace leman::ui
