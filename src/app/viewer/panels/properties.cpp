#include <imgui.h>

#include "app/viewer/panels/panels.h"

namespace leman::app {

// The selection's properties, or how to use the view when nothing is selected.
void properties(Context& c) {
  const ViewState& v = c.view;
  ImGui::SetNextWindowPos(ImVec2(8, 336), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(300, 330), ImGuiCond_FirstUseEver);
  ImGui::Begin("Properties");
  const model::Rig* rig = c.stage.rig();
  if (v.paint.on) {  // the skin paint brush first, whatever is selected: paint mode acts on the skin
    paint_brush(c);
    ImGui::Separator();
  }
  if (v.selection == Selection::joint && v.joint >= 0) {
    joint_properties(c);
  } else if (v.selection == Selection::muscle && v.muscle >= 0) {
    muscle_properties(c);
  } else if (v.selection == Selection::skin && rig && v.vertex < rig->skin.mesh.vertices.rows()) {
    skin_properties(c);
  } else {
    ImGui::TextWrapped("Click a joint, a muscle or the skin to select it. Drag to orbit, right-drag to pan, "
                       "wheel to zoom. Ctrl+drag pulls the skin; Alt+drag moves the selected joint by inverse "
                       "kinematics; Shift+drag moves the selected joint or muscle. Space plays, K keys the posture, Ctrl+Z / Ctrl+Y undo and redo.");
  }
  ImGui::End();
}

}  // namespace leman::app
