#include "app/viewer/scene_draw.h"

#include <algorithm>

namespace leman::app {
namespace {

Eigen::Vector4f muscle_colour(size_t i) {
  static const float palette[][3] = {{0.74f, 0.27f, 0.24f}, {0.80f, 0.47f, 0.25f}, {0.62f, 0.25f, 0.36f},
                                     {0.78f, 0.36f, 0.30f}, {0.70f, 0.55f, 0.30f}, {0.55f, 0.22f, 0.22f},
                                     {0.84f, 0.40f, 0.42f}, {0.66f, 0.40f, 0.22f}};
  const auto& c = palette[i % (sizeof palette / sizeof palette[0])];
  return {c[0], c[1], c[2], 1.0f};
}

// The optional overlays, for at most ~4 000 skin vertices spread over the skin: each vertex's
// connective-tissue anchor (a line to it, brighter where the tissue is stiffer; pinned
// vertices to their pin target, in orange), and the fat (from the nearest muscle surface out
// by the vertex's fat thickness, in yellow: the layer the skin rests on).
void layer_lines(const Context& c, const std::vector<Iso3>& joints, std::vector<ui::GizmoLine>& out) {
  const model::Rig* rig = c.stage.rig();
  const Positions& skin = c.stage.skin();
  const Layers& show = c.view.show;
  if (!rig || skin.rows() == 0 || (!show.anchors && !show.fat)) return;
  const model::SkinRest& r = rig->skin;
  const long n = std::min<long>(skin.rows(), r.mesh.vertices.rows());
  const long stride = std::max<long>(1, n / 4000);
  if (show.anchors && r.anchor_link.size() >= n && r.tissue_stiffness.size() >= n) {
    const double top = std::max(r.tissue_stiffness.head(n).maxCoeff(), 1e-12);
    for (long i = 0; i < n; i += stride) {
      const Vec3 p = skin.row(i);
      if (r.pin_link.size() > i && r.pin_link[i] >= 0 && size_t(r.pin_link[i]) < joints.size()) {
        out.push_back({p, joints[size_t(r.pin_link[i])] * Vec3(r.pin_local.row(i)), {1.0f, 0.55f, 0.15f, 0.9f}});
        continue;
      }
      if (r.anchor_link[i] < 0 || size_t(r.anchor_link[i]) >= joints.size()) continue;
      const float k = float(0.25 + 0.75 * r.tissue_stiffness[i] / top);
      out.push_back({p, rig->anchor_at(i, joints), {0.30f, 0.85f, 0.85f, k}});
    }
  }
  if (show.fat && r.fat.size() >= n && !rig->muscle_sets.empty()) {
    Positions at(n / stride + 1, 3);
    long m = 0;
    for (long i = 0; i < n; i += stride) at.row(m++) = skin.row(i);
    at.conservativeResize(m, 3);
    VecX d;
    Positions g;
    VecXi which;
    const auto acts = c.activations();
    rig->muscles_at(joints, &acts).query(at, d, g, which);
    for (long k = 0, i = 0; k < m; ++k, i += stride) {
      if (which[k] < 0) continue;
      const Vec3 nrm = g.row(k).normalized();
      const Vec3 surface = Vec3(at.row(k)) - d[k] * nrm;
      out.push_back({surface, surface + r.fat[i] * nrm, {0.98f, 0.85f, 0.25f, 0.9f}});
    }
  }
}

// The selected joint or skin vertex is ringed, on top of everything.
void selection_mark(const Context& c, const std::vector<Iso3>& joints, std::vector<ui::GizmoLine>& out) {
  const ViewState& v = c.view;
  const Positions& skin = c.stage.skin();
  Vec3 marked;
  if (v.selection == Selection::joint && v.joint >= 0 && size_t(v.joint) < joints.size() && v.show.bones)
    marked = joints[size_t(v.joint)].translation();
  else if (v.selection == Selection::skin && v.vertex >= 0 && v.vertex < skin.rows())
    marked = skin.row(v.vertex).transpose();
  else
    return;
  ui::add_screen_circle(out, v.camera, marked, 0.12 * ui::gizmo_radius(v.camera, marked), {1.0f, 0.88f, 0.20f, 1.0f}, 24);
}

}  // namespace

std::vector<Aff3> placed_muscles(const Context& c, const Tool* active) {
  const model::Rig* rig = c.stage.rig();
  if (!rig) return {};
  const auto acts = c.activations();
  std::vector<Aff3> xf = rig->muscle_transforms(c.joints(), &acts);
  if (active) active->place_muscles(c, xf);
  return xf;
}

ui::SceneView scene_view(const Context& c, const std::vector<std::unique_ptr<Tool>>& tools, const Tool* active) {
  const model::Scene& s = c.scene();
  const ViewState& v = c.view;
  const Stage& st = c.stage;
  ui::SceneView view;
  std::vector<Iso3> joints = c.joints();
  if (active) active->place_joints(c, joints);
  if (st.rig() && st.skin().rows() > 0 && v.show.skin) {
    view.skin.vertices = st.skin();
    view.skin.triangles = st.rig()->skin.mesh.triangles;
    view.skin.color = Eigen::Vector4f(0.93f, 0.80f, 0.70f, 1.0f);
  }
  view.skin_alpha = v.show.skin_alpha;
  view.muscle_alpha = v.show.muscle_alpha;
  view.wireframe = v.show.wireframe;
  layer_lines(c, joints, view.lines);
  if (st.rig() && v.show.muscles) {
    for (size_t m = 0; m < st.muscle_local().size() && m < st.muscle_world().size(); ++m) {
      ui::DrawMesh dm;
      dm.vertices = st.muscle_world()[m];
      dm.triangles = st.muscle_local()[m].triangles;
      dm.color = v.selection == Selection::muscle && int(m) == v.muscle ? Eigen::Vector4f(0.95f, 0.85f, 0.35f, 1)
                                                                         : muscle_colour(m);
      view.muscles.push_back(std::move(dm));
    }
  }
  if (v.show.bones)
    for (size_t j = 0; j < s.skeleton.joints.size(); ++j) {
      view.joints.push_back(joints[j].translation());
      if (s.skeleton.joints[j].parent >= 0)
        view.bones.emplace_back(joints[size_t(s.skeleton.joints[j].parent)].translation(), joints[j].translation());
    }
  for (const auto& t : tools) t->draw_overlay(c, t.get() == active, active != nullptr, view.handles);
  selection_mark(c, joints, view.handles);
  double floor = 0;
  if (st.skin().rows() > 0) floor = st.skin().col(1).minCoeff();
  for (const auto& j : joints) floor = std::min(floor, j.translation().y());
  view.floor_y = floor - 0.02;
  return view;
}

}  // namespace leman::app
