#include "app/viewer/panels/panels.h"

#include <imgui.h>

namespace leman::app {

void draw_panels(Context& c) {
  main_menu(c);
  outliner(c);
  properties(c);
  timeline(c);
  simulation_panel(c);
  messages(c);
  popups(c);
}

bool combo(const char* label, std::string& value, const char* const* names, int count) {
  int at = 0;
  for (int k = 0; k < count; ++k)
    if (value == names[k]) at = k;
  if (!ImGui::Combo(label, &at, names, count)) return false;
  value = names[at];
  return true;
}

}  // namespace leman::app
