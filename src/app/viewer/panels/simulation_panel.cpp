#include <imgui.h>

#include "app/viewer/panels/panels.h"

namespace leman::app {

// The running simulation: on or off, its figures, friction and damping, and the skin's source.
void simulation_panel(Context& c) {
  const model::Scene& s = c.scene();
  const Stage& st = c.stage;
  int w = 0, h = 0;
  c.size(w, h);
  ImGui::SetNextWindowPos(ImVec2(float(w) - 316, 28), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(308, 300), ImGuiCond_FirstUseEver);
  ImGui::Begin("Simulation");
  if (!st.rig_error().empty()) ImGui::TextWrapped("no skin: %s", st.rig_error().c_str());
  if (ImGui::Checkbox("simulate", &c.view.simulate) && st.worker()) st.worker()->set_running(c.view.simulate);
  ImGui::SameLine();
  if (ImGui::Button("Reset")) c.stage.restart_sim(s, c.joints(), c.activations(), c.view.simulate);
  if (st.rig()) ImGui::Text("%ld skin vertices, %d pinned", long(st.rig()->skin.mesh.vertices.rows()), st.rig()->skin.pinned_count());
  const model::StepReport& r = st.report();
  ImGui::Text("steps %ld, last %.1f ms (%d iterations)", st.steps(), r.ms, r.iterations);
  ImGui::Text("display %.0f frames/s", ImGui::GetIO().Framerate);
  ImGui::Text("penetration %.2f mm, fat short by %.2f mm", 1e3 * r.max_penetration, 1e3 * r.max_fat_violation);
  ImGui::Text("contacts %d%s", r.contacts, r.finite ? "" : "  NON-FINITE (undone)");
  float friction = float(s.simulation.friction), damping = float(s.simulation.damping);
  ImGui::SliderFloat("friction", &friction, 0.0f, 1.0f);
  if (ImGui::IsItemDeactivatedAfterEdit()) c.command(json{{"cmd", "set_sim"}, {"friction", friction}});
  ImGui::SliderFloat("damping", &damping, 0.0f, 20.0f, "%.2f /s");
  if (ImGui::IsItemDeactivatedAfterEdit()) c.command(json{{"cmd", "set_sim"}, {"damping", damping}});
  if (ImGui::Button("Generate skin")) c.command(json{{"cmd", "set_skin"}, {"source", "generate"}});
  ImGui::SameLine();
  if (ImGui::Button("Refine skin x2"))
    c.session.start_command_job(json{{"cmd", "refine"}, {"factor", 2}}.dump(), "refining the skin");
  // A skin made elsewhere: an OBJ or PLY beside the scene (or on LEMAN_ASSET_PATH).
  ImGui::Text("skin: %s%s%s", s.skin.source.c_str(), s.skin.mesh.empty() ? "" : " ", s.skin.mesh.c_str());
  static char mesh_path[256] = "";
  ImGui::SetNextItemWidth(170);
  ImGui::InputText("##skinmesh", mesh_path, sizeof mesh_path);
  ImGui::SameLine();
  if (ImGui::Button("Use mesh skin")) c.command(json{{"cmd", "set_skin"}, {"source", "mesh"}, {"mesh", std::string(mesh_path)}});
  // The joints' tissue (both rebuild the rig): the band of anchors that follows both bones, and
  // the gap the skin keeps from each joint's plane.
  float blend = float(s.tissue.joint_blend), gap = float(s.tissue.joint_gap);
  ImGui::SliderFloat("joint blend", &blend, 0.0f, 0.5f, "%.2f of the bone");
  if (ImGui::IsItemDeactivatedAfterEdit()) c.command(json{{"cmd", "set_tissue"}, {"joint_blend", blend}});
  ImGui::SliderFloat("joint gap", &gap, 0.0f, 0.5f, "%.2f (0: off)");
  if (ImGui::IsItemDeactivatedAfterEdit()) c.command(json{{"cmd", "set_tissue"}, {"joint_gap", gap}});
  ImGui::End();
}

}  // namespace leman::app
