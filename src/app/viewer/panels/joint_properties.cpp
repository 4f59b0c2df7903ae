#include <imgui.h>

#include "app/viewer/actions.h"
#include "app/viewer/panels/panels.h"

namespace leman::app {
namespace {

// The joint's DOFs as set_joint takes them, without entry `skip`.
json dofs_json(const model::Joint& jt, size_t skip) {
  json dofs = json::array();
  for (size_t k = 0; k < jt.dofs.size(); ++k)
    if (k != skip)
      dofs.push_back({{"axis", std::string(1, jt.dofs[k].axis)}, {"min", jt.dofs[k].min_deg}, {"max", jt.dofs[k].max_deg}});
  return dofs;
}

// Its posture (a slider per DOF), its place on its parent, its parent and its DOFs' axes and
// limits.
void joint_pose_and_shape(Context& c, const model::Scene& s, const model::Joint& jt) {
  const int sel = c.view.joint;
  const model::Pose pose = c.pose();
  for (size_t d = 0; d < jt.dofs.size(); ++d) {
    float v = float(pose.dofs[s.skeleton.dof_offset(sel) + long(d)]);
    const std::string label = std::string("rotate ") + jt.dofs[d].axis;
    if (ImGui::SliderFloat(label.c_str(), &v, float(jt.dofs[d].min_deg), float(jt.dofs[d].max_deg), "%.1f deg") ||
        ImGui::IsItemDeactivatedAfterEdit()) {
      if (!ImGui::IsItemActive()) {
        c.command(json{{"cmd", "set_dof"}, {"joint", jt.name}, {"axis", std::string(1, jt.dofs[d].axis)}, {"value", v}});
        c.view.use_animation = false;
      }
    }
  }
  // The joint's place on its parent and its DOF limits (set_joint on release).
  float off[3] = {float(jt.offset.x()), float(jt.offset.y()), float(jt.offset.z())};
  ImGui::DragFloat3("offset", off, 0.001f, -10.0f, 10.0f, "%.3f m");
  if (ImGui::IsItemDeactivatedAfterEdit())
    c.command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"offset", {off[0], off[1], off[2]}}});
  // Re-parent (set_joint parent): any joint but this one and those below it. The command runs
  // after the panels, which still read this joint.
  if (jt.parent >= 0 && ImGui::BeginCombo("parent", s.skeleton.joints[size_t(jt.parent)].name.c_str())) {
    for (size_t k = 0; k < s.skeleton.joints.size(); ++k) {
      bool below = false;
      for (int a = int(k); a >= 0 && !below; a = s.skeleton.joints[size_t(a)].parent) below = a == sel;
      if (below) continue;
      if (ImGui::Selectable(s.skeleton.joints[k].name.c_str(), int(k) == jt.parent) && int(k) != jt.parent)
        c.deferred = json{{"cmd", "set_joint"}, {"name", jt.name}, {"parent", s.skeleton.joints[k].name}};
    }
    ImGui::EndCombo();
  }
  // DOFs: axis and limits each, added and removed (set_joint; new axes drop their keys).
  for (size_t d = 0; d < jt.dofs.size(); ++d) {
    ImGui::PushID(int(d));
    int axis = jt.dofs[d].axis - 'x';
    ImGui::SetNextItemWidth(48);
    if (ImGui::Combo("##axis", &axis, "x\0y\0z\0")) {
      json dofs = dofs_json(jt, size_t(-1));
      dofs[d]["axis"] = std::string(1, char('x' + axis));
      c.command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"dofs", dofs}});
    }
    ImGui::SameLine();
    float lim[2] = {float(jt.dofs[d].min_deg), float(jt.dofs[d].max_deg)};
    ImGui::SetNextItemWidth(150);
    ImGui::DragFloat2("limits", lim, 0.5f, -720.0f, 720.0f, "%.1f deg");
    if (ImGui::IsItemDeactivatedAfterEdit()) {
      json dofs = dofs_json(jt, size_t(-1));
      dofs[d]["min"] = lim[0];
      dofs[d]["max"] = lim[1];
      c.command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"dofs", dofs}});
    }
    ImGui::SameLine();
    if (ImGui::SmallButton("-")) c.command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"dofs", dofs_json(jt, d)}});
    ImGui::PopID();
  }
  if (jt.dofs.size() < 3 && ImGui::Button("Add DOF")) {
    json dofs = dofs_json(jt, size_t(-1));
    char free_axis = 'z';
    for (char a : {'z', 'y', 'x'}) {
      bool used = false;
      for (const auto& d : jt.dofs) used = used || d.axis == a;
      if (!used) {
        free_axis = a;
        break;
      }
    }
    dofs.push_back({{"axis", std::string(1, free_axis)}, {"min", -90}, {"max", 90}});
    c.command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"dofs", dofs}});
  }
  ImGui::TextDisabled("Shift-drag in the view moves the joint");
}

// New joints and muscles on this one, pins, and deleting it.
void joint_additions(Context& c, const model::Scene& s, const model::Joint& jt) {
  static char child[64] = "joint";
  ImGui::InputText("new joint", child, sizeof child);
  if (ImGui::Button("Add child joint"))
    c.command(json{{"cmd", "add_joint"}, {"name", std::string(child)}, {"parent", jt.name},
                   {"offset", {0.2, 0, 0}}, {"dofs", {{{"axis", "z"}, {"min", -90}, {"max", 90}}}}});
  if (ImGui::Button("Add muscle on this link"))
    c.deferred = json{{"cmd", "add_muscle"}, {"name", jt.name + "_muscle" + std::to_string(s.muscles.size())},
                      {"link", jt.name}, {"axes", {0.08, 0.035, 0.035}}, {"position", {0.08, 0, 0}}};
  ImGui::SameLine();
  if (ImGui::Button("Add blobby muscle"))  // two soft keys along the link
    c.deferred = json{{"cmd", "add_muscle"}, {"name", jt.name + "_blob" + std::to_string(s.muscles.size())},
                      {"kind", "blobby"}, {"link", jt.name}, {"position", {0.08, 0, 0}}, {"threshold", 0.5},
                      {"keys", {{{"centre", {-0.03, 0, 0}}, {"radius", 0.06}, {"weight", 1.0}},
                                {{"centre", {0.03, 0, 0}}, {"radius", 0.05}, {"weight", 1.0}}}}};
  static float pin_radius = 0.03f;
  ImGui::SliderFloat("pin radius", &pin_radius, 0.005f, 0.2f, "%.3f m");
  if (ImGui::Button("Pin skin to this joint")) c.command(json{{"cmd", "add_pin"}, {"joint", jt.name}, {"radius", pin_radius}});
  if (c.view.joint > 0 && ImGui::Button("Delete joint")) delete_selection(c);
}

}  // namespace

void joint_properties(Context& c) {
  const model::Scene& s = c.scene();
  const auto& jt = s.skeleton.joints[size_t(c.view.joint)];
  ImGui::Text("joint %s", jt.name.c_str());
  joint_pose_and_shape(c, s, jt);
  ImGui::Separator();
  joint_additions(c, s, jt);
}

}  // namespace leman::app
