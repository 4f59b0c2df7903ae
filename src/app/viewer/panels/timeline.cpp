#include <imgui.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "app/viewer/actions.h"
#include "app/viewer/panels/panels.h"

namespace leman::app {

// Play, key, scrub the time; the keys' times, and removing or moving the nearest one.
void timeline(Context& c) {
  const model::Scene& s = c.scene();
  ViewState& v = c.view;
  int w = 0, h = 0;
  c.size(w, h);
  ImGui::SetNextWindowPos(ImVec2(316, float(h) - 120), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(float(w) - 640, 112), ImGuiCond_FirstUseEver);
  ImGui::Begin("Timeline");
  if (ImGui::Button(v.playing ? "Pause" : "Play")) toggle_play(c);
  ImGui::SameLine();
  if (ImGui::Button("Key posture")) add_key(c);
  ImGui::SameLine();
  const double duration = std::max(s.animation.duration(), 1.0);
  float t = float(v.time);
  ImGui::SetNextItemWidth(-1);
  if (ImGui::SliderFloat("##time", &t, 0.0f, float(duration), "%.2f s")) {
    v.time = t;
    v.use_animation = true;
  }
  std::string keys = "keys:";
  for (const auto& k : s.animation.keys) {
    char b[32];
    std::snprintf(b, sizeof b, " %.2f", k.time);
    keys += b;
  }
  ImGui::TextUnformatted(keys.c_str());
  if (!s.animation.keys.empty()) {
    double best = s.animation.keys[0].time;
    for (const auto& k : s.animation.keys)
      if (std::abs(k.time - v.time) < std::abs(best - v.time)) best = k.time;
    ImGui::SameLine();
    if (ImGui::Button("Remove nearest key")) c.command(json{{"cmd", "remove_key"}, {"time", best}});
    ImGui::SameLine();
    if (ImGui::Button("Move nearest key here") && std::abs(best - v.time) > 1e-6)
      c.command(json{{"cmd", "move_key"}, {"from", best}, {"to", v.time}});
  }
  ImGui::End();
}

}  // namespace leman::app
