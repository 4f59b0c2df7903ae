#include "app/render_scene.h"

#include <algorithm>
#include <cmath>

#include "ui/camera.h"
#include "ui/offscreen.h"
#include "ui/png.h"
#include "ui/renderer.h"

namespace leman::app {
namespace {

// Muscle colours: muted reds, ochres and plums, like an anatomy plate; cycled per muscle.
Eigen::Vector4f muscle_colour(size_t i) {
  static const float palette[][3] = {{0.74f, 0.27f, 0.24f}, {0.80f, 0.47f, 0.25f},
                                     {0.62f, 0.25f, 0.36f}, {0.78f, 0.36f, 0.30f},
                                     {0.70f, 0.55f, 0.30f}, {0.55f, 0.22f, 0.22f},
                                     {0.84f, 0.40f, 0.42f}, {0.66f, 0.40f, 0.22f}};
  const auto& c = palette[i % (sizeof palette / sizeof palette[0])];
  return {c[0], c[1], c[2], 1.0f};
}

}  // namespace

void render_png(const model::Scene& scene, const model::Rig& rig, const Positions& skin,
                const std::vector<Iso3>& joints, const std::vector<double>& activations,
                const std::string& path, const RenderRequest& req) {
  ui::SceneView view;
  view.skin.vertices = skin;
  view.skin.triangles = rig.skin.mesh.triangles;
  view.skin.color = Eigen::Vector4f(0.93f, 0.80f, 0.70f, 1.0f);
  view.skin_alpha = req.skin_alpha;
  const auto xf = rig.muscle_transforms(joints, &activations);
  view.wireframe = req.wireframe;
  for (size_t m = 0; req.muscles && m < rig.muscle_sets.size(); ++m) {
    ui::DrawMesh dm;
    rig.muscle_sets[m].polygonise(dm.vertices, dm.triangles);
    for (long i = 0; i < dm.vertices.rows(); ++i)
      dm.vertices.row(i) = (xf[m] * Vec3(dm.vertices.row(i))).transpose();
    dm.color = muscle_colour(m);
    view.muscles.push_back(std::move(dm));
  }
  const auto& sk = scene.skeleton;
  for (size_t j = 0; req.bones && j < sk.joints.size(); ++j) {
    view.joints.push_back(joints[j].translation());
    if (sk.joints[j].parent >= 0)
      view.bones.emplace_back(joints[size_t(sk.joints[j].parent)].translation(), joints[j].translation());
  }
  Box3 box;
  for (long i = 0; i < skin.rows(); ++i) box.extend(Vec3(skin.row(i)));
  for (const auto& j : joints) box.extend(j.translation());
  view.floor_y = box.min.y() - 0.02;
  ui::OffscreenContext ctx(req.width, req.height);
  ctx.bind();
  ui::Renderer renderer;
  renderer.draw(view, ui::Camera::framing(box, req.yaw_deg, req.pitch_deg), req.width, req.height);
  ui::write_png(path, req.width, req.height, ctx.read_rgba());
}

}  // namespace leman::app
