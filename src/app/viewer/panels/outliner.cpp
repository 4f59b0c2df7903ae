#include <imgui.h>

#include <functional>
#include <vector>

#include "app/viewer/actions.h"
#include "app/viewer/panels/panels.h"

namespace leman::app {

// The joint tree with each joint's muscles under it; a click selects.
void outliner(Context& c) {
  const model::Scene& s = c.scene();
  const ViewState& v = c.view;
  ImGui::SetNextWindowPos(ImVec2(8, 28), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(230, 300), ImGuiCond_FirstUseEver);
  ImGui::Begin("Outliner");
  std::vector<std::vector<int>> kids(s.skeleton.joints.size());
  for (size_t j = 1; j < s.skeleton.joints.size(); ++j) kids[size_t(s.skeleton.joints[j].parent)].push_back(int(j));
  std::function<void(int)> node = [&](int j) {
    const auto& jt = s.skeleton.joints[size_t(j)];
    ImGuiTreeNodeFlags f = ImGuiTreeNodeFlags_DefaultOpen | ImGuiTreeNodeFlags_OpenOnArrow;
    if (v.selection == Selection::joint && v.joint == j) f |= ImGuiTreeNodeFlags_Selected;
    const bool open = ImGui::TreeNodeEx(("joint " + jt.name).c_str(), f);
    if (ImGui::IsItemClicked()) select(c, Selection::joint, j);
    if (open) {
      for (size_t m = 0; m < s.muscles.size(); ++m)
        if (s.muscles[m].link == jt.name) {
          const bool sel = v.selection == Selection::muscle && v.muscle == int(m);
          if (ImGui::Selectable(("  muscle " + s.muscles[m].name).c_str(), sel)) select(c, Selection::muscle, int(m));
        }
      for (int k : kids[size_t(j)]) node(k);
      ImGui::TreePop();
    }
  };
  if (!s.skeleton.joints.empty()) node(0);
  ImGui::End();
}

}  // namespace leman::app
