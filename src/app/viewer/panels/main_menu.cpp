#include <imgui.h>

#include "app/viewer/actions.h"
#include "app/viewer/panels/panels.h"

namespace leman::app {

void main_menu(Context& c) {
  ViewState& v = c.view;
  Session& ses = c.session;
  if (!ImGui::BeginMainMenuBar()) return;
  if (ImGui::BeginMenu("File")) {
    if (ImGui::MenuItem("Save", "Ctrl+S")) ses.save();
    if (ImGui::MenuItem("Open...", "Ctrl+O")) v.dialogs.open = true;
    if (ImGui::BeginMenu("Open recent")) {
      for (const auto& r : Session::recent())
        if (ImGui::MenuItem(r.c_str())) v.dialogs.open_request = r;
      ImGui::EndMenu();
    }
    if (ImGui::MenuItem("Save as...")) v.dialogs.save_as = true;
    if (ImGui::MenuItem("Export glTF (bake)...", "Ctrl+E")) v.dialogs.export_glb = true;
    if (ImGui::MenuItem("Quit")) v.dialogs.quit = true;
    ImGui::EndMenu();
  }
  if (ImGui::BeginMenu("Edit")) {
    if (ImGui::MenuItem("Undo", "Ctrl+Z", false, ses.doc().can_undo())) ses.undo();
    if (ImGui::MenuItem("Redo", "Ctrl+Y", false, ses.doc().can_redo())) ses.redo();
    ImGui::EndMenu();
  }
  if (ImGui::BeginMenu("View")) {
    ImGui::MenuItem("Skin", nullptr, &v.show.skin);
    ImGui::MenuItem("Muscles", nullptr, &v.show.muscles);
    ImGui::MenuItem("Bones", nullptr, &v.show.bones);
    ImGui::MenuItem("Wireframe", "W", &v.show.wireframe);
    ImGui::SliderFloat("skin opacity", &v.show.skin_alpha, 0.0f, 1.0f);
    ImGui::SliderFloat("muscle opacity", &v.show.muscle_alpha, 0.1f, 1.0f);
    ImGui::MenuItem("Tissue anchors", nullptr, &v.show.anchors);
    ImGui::MenuItem("Fat offset", nullptr, &v.show.fat);
    if (ImGui::MenuItem("Frame selection", "F")) frame_selection(c);
    if (ImGui::MenuItem("Frame all")) frame_all(c);
    ImGui::EndMenu();
  }
  // The sculpt mode's button: a left drag on the selected muscle sculpts it (the muscle panel
  // holds the brush).
  if (ImGui::MenuItem(v.sculpt.on ? "[Sculpt]" : "Sculpt", "S", v.sculpt.on)) {
    v.sculpt.on = !v.sculpt.on;
    if (v.sculpt.on) v.paint.on = false;
  }
  // The skin paint mode's: a left drag on the skin paints its fat or tissue (the Properties
  // panel holds the brush).
  if (ImGui::MenuItem(v.paint.on ? "[Paint skin]" : "Paint skin", "B", v.paint.on)) {
    v.paint.on = !v.paint.on;
    if (v.paint.on) v.sculpt.on = false;
  }
  ImGui::Text("   %s%s", ses.path().empty() ? "untitled" : ses.path().c_str(), ses.unsaved() ? " *" : "");
  ImGui::EndMainMenuBar();
}

}  // namespace leman::app
