#include "app/viewer/actions.h"

#include <algorithm>
#include <cmath>

namespace leman::app {

void select(Context& c, Selection s, int index) {
  ViewState& v = c.view;
  v.selection = s;
  if (s == Selection::joint) v.joint = index;
  if (s == Selection::muscle) {
    v.muscle = index;
    v.joint = c.scene().skeleton.find(c.scene().muscles[size_t(index)].link);
  }
}

namespace {

// The joint nearest the eye within `tol` of the ray (o, d), else the parent of the nearest bone
// within half of it; -1 when none.
int pick_joint(const Context& c, const Vec3& o, const Vec3& d, double tol) {
  const model::Skeleton& sk = c.scene().skeleton;
  const auto joints = c.joints();
  int best_joint = -1;
  double best_t = 1e300;
  for (size_t j = 0; j < joints.size(); ++j) {
    const Vec3 p = joints[j].translation();
    const double t = (p - o).dot(d);
    if (t > 0 && (o + t * d - p).norm() < tol && t < best_t) {
      best_t = t;
      best_joint = int(j);
    }
  }
  // Bones: the closest approach of the ray to each segment, within half the joint tolerance.
  for (size_t j = 0; j < joints.size() && best_joint < 0; ++j) {
    const int parent = j < sk.joints.size() ? sk.joints[j].parent : -1;
    if (parent < 0) continue;
    const Vec3 a = joints[size_t(parent)].translation(), b = joints[j].translation();
    const Vec3 u = b - a;
    const double uu = u.dot(u), ud = u.dot(d);
    const double den = uu - ud * ud;  // |d| = 1
    if (uu < 1e-12 || den < 1e-12) continue;
    const Vec3 w = a - o;
    const double s = std::clamp((ud * w.dot(d) - w.dot(u)) / den, 0.0, 1.0);
    const Vec3 q = a + s * u;
    const double t = (q - o).dot(d);
    if (t > 0 && (o + t * d - q).norm() < 0.5 * tol && t < best_t) {
      best_t = t;
      best_joint = parent;
    }
  }
  return best_joint;
}

}  // namespace

void pick(Context& c, double mx, double my) {
  const ViewState& v = c.view;
  const Vec3 o = v.camera.eye(), d = c.ray(mx, my);
  if (v.show.bones) {
    const int j = pick_joint(c, o, d, 0.012 * v.camera.distance);
    if (j >= 0) {
      select(c, Selection::joint, j);
      return;
    }
  }
  // The nearest surface that is shown: hidden layers let the ray through.
  const Stage& st = c.stage;
  Vec3 from = o;
  for (int layer = 0; layer < 64; ++layer) {
    const auto hit = st.picker().pick(from, d);
    if (!hit) break;
    if (hit->mesh == st.skin_pick()) {
      if (v.show.skin) {
        const auto tri = st.rig()->skin.mesh.triangles.row(hit->triangle);
        const double w[3] = {1 - hit->u - hit->v, hit->u, hit->v};
        c.view.vertex = tri[w[1] > w[0] && w[1] > w[2] ? 1 : w[2] > w[0] ? 2 : 0];
        select(c, Selection::skin, int(c.view.vertex));
        return;
      }
    } else if (v.show.muscles) {
      for (size_t m = 0; m < st.muscle_pick().size(); ++m)
        if (st.muscle_pick()[m] == hit->mesh) {
          select(c, Selection::muscle, int(m));
          return;
        }
    }
    from = hit->point + d * (1e-6 * std::max(1.0, v.camera.distance));
  }
  select(c, Selection::none, -1);
}

void toggle_play(Context& c) {
  c.view.playing = !c.view.playing;
  if (c.view.playing) c.view.use_animation = true;
}

void add_key(Context& c) {
  const model::Scene& s = c.scene();
  if (c.view.use_animation && !s.animation.keys.empty()) commit_pose(c, c.pose());
  c.command(json{{"cmd", "add_key"}, {"time", c.view.time}});
}

void commit_pose(Context& c, const model::Pose& p) {
  const auto& sk = c.scene().skeleton;
  json joints = json::object();
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    if (sk.joints[j].dofs.empty()) continue;
    std::vector<double> v;
    for (size_t d = 0; d < sk.joints[j].dofs.size(); ++d) v.push_back(p.dofs[sk.dof_offset(int(j)) + long(d)]);
    joints[sk.joints[j].name] = v;
  }
  if (c.command(json{{"cmd", "set_pose"}, {"joints", joints}})) c.view.use_animation = false;
}

void delete_selection(Context& c) {
  const model::Scene& s = c.scene();
  ViewState& v = c.view;
  if (v.selection == Selection::muscle && v.muscle >= 0)
    c.command(json{{"cmd", "remove_muscle"}, {"name", s.muscles[size_t(v.muscle)].name}});
  else if (v.selection == Selection::joint && v.joint > 0)
    c.command(json{{"cmd", "remove_joint"}, {"name", s.skeleton.joints[size_t(v.joint)].name}});
  v.selection = Selection::none;
}

void frame_selection(Context& c) {
  Box3 box;
  const auto joints = c.joints();
  const model::Skeleton& sk = c.scene().skeleton;
  const ViewState& v = c.view;
  const Positions& skin = c.stage.skin();
  if (v.selection == Selection::joint && v.joint >= 0 && size_t(v.joint) < joints.size()) {
    box.extend(joints[size_t(v.joint)].translation());
    for (size_t j = 0; j < sk.joints.size() && j < joints.size(); ++j)
      if (sk.joints[j].parent == v.joint || int(j) == sk.joints[size_t(v.joint)].parent) box.extend(joints[j].translation());
  } else if (v.selection == Selection::muscle && v.muscle >= 0 && size_t(v.muscle) < c.stage.muscle_world().size()) {
    const Positions& m = c.stage.muscle_world()[size_t(v.muscle)];
    for (long i = 0; i < m.rows(); ++i) box.extend(Vec3(m.row(i)));
  } else if (v.selection == Selection::skin && v.vertex >= 0 && v.vertex < skin.rows()) {
    box.extend(Vec3(skin.row(v.vertex)));
  }
  if (box.empty()) return frame_all(c);
  box = box.padded(0.05);
  c.view.camera = ui::Camera::framing(box, v.camera.yaw_deg, v.camera.pitch_deg);
}

void frame_all(Context& c) {
  Box3 box;
  for (const auto& j : c.joints()) box.extend(j.translation());
  const Positions& skin = c.stage.skin();
  for (long i = 0; i < skin.rows(); ++i) box.extend(Vec3(skin.row(i)));
  if (box.empty()) box.extend(Vec3::Zero());
  box = box.padded(0.1);
  const double yaw = c.view.camera.yaw_deg;
  c.view.camera = ui::Camera::framing(box, yaw == 0 ? 25 : yaw, 15);
}

void open_scene(Context& c, const std::string& path) {
  if (!c.session.open(path)) return;
  ViewState& v = c.view;
  v.selection = Selection::none;
  v.time = 0;
  v.playing = v.use_animation = false;
  c.stage.forget();
  c.stage.rebuild(c.scene(), c.joints(), c.activations(), v.simulate);
  frame_all(c);
  if (c.session.take_recovery_offer()) v.dialogs.recovery = true;
  c.log("opened " + path);
}

void recover(Context& c) {
  if (!c.session.recover()) return;
  c.stage.rebuild(c.scene(), c.joints(), c.activations(), c.view.simulate);
  c.log("recovered " + c.session.recovery());
}

}  // namespace leman::app
