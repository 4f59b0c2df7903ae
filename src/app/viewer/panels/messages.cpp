#include <imgui.h>

#include "app/viewer/panels/panels.h"

namespace leman::app {

// The session's log, scrolled to the newest line.
void messages(Context& c) {
  int w = 0, h = 0;
  c.size(w, h);
  ImGui::SetNextWindowPos(ImVec2(float(w) - 316, float(h) - 200), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(308, 192), ImGuiCond_FirstUseEver);
  ImGui::Begin("Messages");
  for (const auto& m : c.session.messages()) ImGui::TextWrapped("%s", m.c_str());
  if (ImGui::GetScrollY() >= ImGui::GetScrollMaxY()) ImGui::SetScrollHereY(1.0f);
  ImGui::End();
}

}  // namespace leman::app
