#include <imgui.h>

#include <cstdio>
#include <functional>

#include "app/viewer/actions.h"
#include "app/viewer/panels/panels.h"

namespace leman::app {
namespace {

// A modal asking for a path: `button` (or Enter) runs `action` on it.
void path_popup(bool& open_flag, const char* title, const char* button, char* buf, size_t size,
                const std::function<void(const std::string&)>& action) {
  if (open_flag) {
    ImGui::OpenPopup(title);
    open_flag = false;
  }
  if (ImGui::BeginPopupModal(title, nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
    if (ImGui::IsWindowAppearing()) ImGui::SetKeyboardFocusHere();
    const bool enter = ImGui::InputText("path", buf, size, ImGuiInputTextFlags_EnterReturnsTrue);
    if (ImGui::Button(button) || enter) {
      action(buf);
      ImGui::CloseCurrentPopup();
    }
    ImGui::SameLine();
    if (ImGui::Button("Cancel")) ImGui::CloseCurrentPopup();
    ImGui::EndPopup();
  }
}

// Opening another scene keeps this one's unsaved changes in its recovery file.
void open_keeping_changes(Context& c, const std::string& path, bool say) {
  if (c.session.unsaved()) {
    if (say) c.log("note: the unsaved changes stay in " + c.session.recovery());
    c.session.autosave();
  }
  open_scene(c, path);
}

void working(Context& c) {
  if (!c.session.busy()) return;
  ImGui::OpenPopup("Working");
  if (ImGui::BeginPopupModal("Working", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
    ImGui::Text("%s", c.session.job_what().c_str());
    ImGui::ProgressBar(float(c.session.job_progress()), ImVec2(300, 0));
    if (ImGui::Button("Cancel")) c.session.cancel_job();
    ImGui::EndPopup();
  }
}

void save_as(Context& c) {
  if (c.view.dialogs.save_as) {
    ImGui::OpenPopup("Save as");
    c.view.dialogs.save_as = false;
  }
  if (ImGui::BeginPopupModal("Save as", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
    static char buf[512] = "";
    if (buf[0] == 0)
      std::snprintf(buf, sizeof buf, "%s", c.session.path().empty() ? "untitled.json" : c.session.path().c_str());
    ImGui::InputText("file", buf, sizeof buf);
    if (ImGui::Button("Save")) {
      c.session.save(buf);
      ImGui::CloseCurrentPopup();
    }
    ImGui::SameLine();
    if (ImGui::Button("Cancel")) ImGui::CloseCurrentPopup();
    ImGui::EndPopup();
  }
}

void recovery(Context& c) {
  if (c.view.dialogs.recovery) {
    ImGui::OpenPopup("Recover");
    c.view.dialogs.recovery = false;
  }
  if (ImGui::BeginPopupModal("Recover", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
    ImGui::Text("Unsaved changes from an earlier session were kept in\n%s", c.session.recovery().c_str());
    ImGui::TextDisabled("Enter recovers, Escape discards");
    const bool enter = ImGui::IsKeyPressed(ImGui::GetKeyIndex(ImGuiKey_Enter), false);
    const bool escape = ImGui::IsKeyPressed(ImGui::GetKeyIndex(ImGuiKey_Escape), false);
    if (ImGui::Button("Recover") || enter) {
      recover(c);
      ImGui::CloseCurrentPopup();
    }
    ImGui::SameLine();
    if (ImGui::Button("Discard") || escape) {
      c.session.discard_recovery();
      ImGui::CloseCurrentPopup();
    }
    ImGui::EndPopup();
  }
}

void quit(Context& c) {
  if (c.view.dialogs.quit) {
    c.view.dialogs.quit = false;
    if (!c.session.unsaved())
      c.window.request_close();
    else
      ImGui::OpenPopup("Unsaved changes");
  }
  if (ImGui::BeginPopupModal("Unsaved changes", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
    ImGui::Text("Save the changes before quitting?");
    if (ImGui::Button("Save")) {
      c.session.save();
      c.window.request_close();
    }
    ImGui::SameLine();
    if (ImGui::Button("Discard")) {
      c.session.forget_changes();  // nothing to recover
      c.window.request_close();
    }
    ImGui::SameLine();
    if (ImGui::Button("Cancel")) ImGui::CloseCurrentPopup();
    ImGui::EndPopup();
  }
}

}  // namespace

void popups(Context& c) {
  static char open_buf[512] = "", export_buf[512] = "export";
  Dialogs& d = c.view.dialogs;
  path_popup(d.open, "Open", "Open", open_buf, sizeof open_buf,
             [&c](const std::string& p) { open_keeping_changes(c, p, true); });
  path_popup(d.export_glb, "Export glTF", "Bake and export", export_buf, sizeof export_buf,
             [&c](const std::string& p) { c.session.export_glb(p); });
  if (!d.open_request.empty()) {
    const std::string p = d.open_request;
    d.open_request.clear();
    open_keeping_changes(c, p, false);
  }
  working(c);
  save_as(c);
  recovery(c);
  quit(c);
}

}  // namespace leman::app
