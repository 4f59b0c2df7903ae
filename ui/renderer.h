// Scene drawing shared by `leman render` and the interactive viewer: translucent skin over opaque
// muscles, bones and joints on top, a floor grid. Needs a current OpenGL 3.3 core context.
#pragma once
#include <memory>
#include <utility>
#include <vector>

#include "core/types.h"
#include "ui/camera.h"
#include "ui/gizmo.h"

namespace leman::ui {

/// A triangle mesh in world units, counter-clockwise seen from outside, with a display colour
/// (sRGB, alpha ignored: SceneView decides transparency).
struct DrawMesh {
  Positions vertices;
  Triangles triangles;
  Eigen::Vector4f color{0.8f, 0.8f, 0.8f, 1};
};

/// Everything one frame shows.
struct SceneView {
  DrawMesh skin;
  float skin_alpha = 0.45f;  ///< < 1: back then front faces blended, no depth write; 0 = hidden
  bool wireframe = false;    ///< also draw the skin's front-facing edges as a wire overlay
  std::vector<DrawMesh> muscles;             ///< each its own colour
  float muscle_alpha = 1.0f;                 ///< < 1: muscles blended under the skin, no depth write
  std::vector<std::pair<Vec3, Vec3>> bones;  ///< parent joint -> child joint, world units
  std::vector<Vec3> joints;                  ///< joint centres, world units
  std::vector<GizmoLine> lines;              ///< overlays (anchors, fat), hidden by opaque muscles
  std::vector<GizmoLine> handles;            ///< manipulation handles, drawn over everything
  bool floor_grid = true;
  double floor_y = 0;  ///< grid plane height, world units
  Eigen::Vector4f background{0.16f, 0.17f, 0.19f, 1};
};

class Renderer {
 public:
  /// Compiles the shaders in the current context; throws Error with the GLSL log on failure.
  Renderer();
  /// Deletes the GL objects; the context that created them must be current.
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  /// Clears and draws `view` into the currently bound framebuffer of size width x height (pixels).
  /// Throws Error on invalid triangle indices or a GL error; GL state is left at defaults.
  void draw(const SceneView& view, const Camera& camera, int width, int height);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace leman::ui
