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

// The skin paint mode's brush: the same widgets in the same places whatever is selected or
// painted, so the panel does not re-lay out when a stroke lands.
void paint_brush(Context& c) {
  PaintBrush& b = c.view.paint;
  ImGui::Checkbox("paint mode (B): left drag on the skin", &b.on);
  static const char* kTargets[] = {"fat", "tissue"};
  static const char* kModes[] = {"add", "subtract", "smooth"};
  static const char* kFalloffs[] = {"smooth", "sphere", "sharp", "constant"};
  combo("paints", b.target, kTargets, 2);
  combo("mode", b.mode, kModes, 3);
  combo("falloff##paint", b.falloff, kFalloffs, 4);
  float radius = float(b.radius);
  if (ImGui::SliderFloat("radius ([ ])##paint", &radius, 0.002f, 0.5f, "%.3f m")) b.radius = radius;
  if (b.mode == "smooth") {
    float blend = float(b.smooth);
    if (ImGui::SliderFloat("blend", &blend, 0.0f, 1.0f)) b.smooth = blend;
  } else if (b.target == "fat") {
    float fat = float(b.fat);
    if (ImGui::SliderFloat("fat", &fat, 0.0001f, 0.05f, "%.4f m")) b.fat = fat;
  } else {
    float tissue = float(b.tissue);
    if (ImGui::SliderFloat("tissue", &tissue, 1e2f, 1e7f, "%.3g", ImGuiSliderFlags_Logarithmic)) b.tissue = tissue;
  }
  ImGui::Checkbox("x##paint", &b.x);
  ImGui::SameLine();
  ImGui::Checkbox("y##paint", &b.y);
  ImGui::SameLine();
  ImGui::Checkbox("z##paint", &b.z);
  ImGui::SameLine();
  ImGui::TextUnformatted("mirror");
  if (b.last)
    ImGui::Text("last stroke from (%.3f, %.3f, %.3f) m; Shift: add <-> subtract", b.last->x(), b.last->y(), b.last->z());
  else
    ImGui::Text("no stroke yet; Shift: add <-> subtract");
}

}  // namespace leman::app
