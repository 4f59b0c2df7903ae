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

struct Pictures::Impl {
  Impl(int w, int h) : ctx(w, h) { ctx.bind(); renderer = std::make_unique<ui::Renderer>(); }
  ui::OffscreenContext ctx;
  std::unique_ptr<ui::Renderer> renderer;  // destroyed before the context
};

Pictures::Pictures(int width, int height) : impl_(std::make_unique<Impl>(width, height)) {}
Pictures::~Pictures() = default;

Box3 picture_box(const Positions& skin, const std::vector<Iso3>& joints) {
  Box3 box;
  for (long i = 0; i < skin.rows(); ++i) box.extend(Vec3(skin.row(i)));
  for (const auto& j : joints) box.extend(j.translation());
  return box;
}

std::vector<unsigned char> Pictures::draw(const model::Scene& scene, const model::Rig& rig, const Positions& skin,
                                          const std::vector<Iso3>& joints, const std::vector<double>& activations,
                                          const RenderRequest& req, const Box3& frame_box) {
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
  Box3 box = frame_box.empty() ? picture_box(skin, joints) : frame_box;
  view.floor_y = box.min.y() - 0.02;  // under the whole character, also in a close-up
  if (req.focus_joint >= 0 && size_t(req.focus_joint) < joints.size()) {
    const Vec3 c = joints[size_t(req.focus_joint)].translation();
    box = Box3();
    box.extend(c - Vec3::Constant(req.focus_radius));
    box.extend(c + Vec3::Constant(req.focus_radius));
  }
  impl_->ctx.bind();
  impl_->renderer->draw(view, ui::Camera::framing(box, req.yaw_deg, req.pitch_deg), req.width, req.height);
  return impl_->ctx.read_rgba();
}

std::vector<unsigned char> contact_sheet(const std::vector<std::vector<unsigned char>>& tiles, int w, int h,
                                         int columns, int& sheet_w, int& sheet_h) {
  const int n = int(tiles.size());
  columns = std::max(1, std::min(columns, n));
  const int rows = (n + columns - 1) / columns;
  sheet_w = columns * w;
  sheet_h = rows * h;
  std::vector<unsigned char> sheet(size_t(sheet_w) * size_t(sheet_h) * 4, 0);
  for (int k = 0; k < n; ++k) {
    const int r = k / columns, c = k % columns;
    for (int y = 0; y < h; ++y) {  // bottom-to-top rows: tile row y lands at sheet row base + y
      const int sy = (rows - 1 - r) * h + y;
      std::copy_n(tiles[size_t(k)].begin() + long(y) * w * 4, size_t(w) * 4,
                  sheet.begin() + (long(sy) * sheet_w + long(c) * w) * 4);
    }
  }
  return sheet;
}

void render_png(const model::Scene& scene, const model::Rig& rig, const Positions& skin,
                const std::vector<Iso3>& joints, const std::vector<double>& activations,
                const std::string& path, const RenderRequest& req) {
  Pictures pictures(req.width, req.height);
  ui::write_png(path, req.width, req.height, pictures.draw(scene, rig, skin, joints, activations, req));
}

}  // namespace leman::app
