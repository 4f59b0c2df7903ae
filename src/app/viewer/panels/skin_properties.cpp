#include <imgui.h>

#include "app/viewer/panels/panels.h"

namespace leman::app {

// The picked skin vertex's layers, and paint strokes there (fat and tissue).
void skin_properties(Context& c) {
  const model::Rig& rig = *c.stage.rig();
  const long v = c.view.vertex;
  const Vec3 rest = rig.skin.mesh.vertices.row(v);
  const Positions& skin = c.stage.skin();
  c.view.brush_point = skin.rows() > v ? Vec3(skin.row(v)) : rest;
  ImGui::Text("skin vertex %ld", v);
  ImGui::Text("fat %.4f m, tissue %.3g N/m per m^2", rig.skin.fat[v], rig.skin.tissue_stiffness[v]);
  ImGui::Text("%s", rig.skin.pin_link[v] >= 0 ? "pinned" : "free");
  static float radius = 0.03f, amount = 0.003f, tissue = 1e5f;
  ImGui::SliderFloat("brush radius", &radius, 0.005f, 0.2f, "%.3f m");
  ImGui::SliderFloat("fat amount", &amount, 0.0005f, 0.02f, "%.4f m");
  auto stroke = [&](const char* cmd, const char* mode, double a) {
    c.command(json{{"cmd", cmd}, {"mode", mode}, {"centre", {rest.x(), rest.y(), rest.z()}}, {"radius", radius}, {"amount", a}});
  };
  if (ImGui::Button("Thicken fat")) stroke("paint_fat", "add", amount);
  ImGui::SameLine();
  if (ImGui::Button("Thin fat")) stroke("paint_fat", "subtract", amount);
  ImGui::SameLine();
  if (ImGui::Button("Smooth fat")) stroke("paint_fat", "smooth", 0.5);
  ImGui::SliderFloat("tissue amount", &tissue, 1e3f, 1e6f, "%.3g", ImGuiSliderFlags_Logarithmic);
  if (ImGui::Button("Stiffen tissue")) stroke("paint_tissue", "add", tissue);
  ImGui::SameLine();
  if (ImGui::Button("Soften tissue")) stroke("paint_tissue", "subtract", tissue);
}

}  // namespace leman::app
