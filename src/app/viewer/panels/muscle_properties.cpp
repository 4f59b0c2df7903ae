#include <imgui.h>

#include <iterator>

#include "app/viewer/actions.h"
#include "app/viewer/panels/panels.h"
#include "implicit/superquadric.h"

namespace leman::app {
namespace {

void superquadric_shape(Context& c, const model::Muscle& m) {
  float axes[3] = {float(m.shape.axes.x()), float(m.shape.axes.y()), float(m.shape.axes.z())};
  ImGui::DragFloat3("semi-axes", axes, 0.001f, 0.005f, 1.0f, "%.3f m");
  if (ImGui::IsItemDeactivatedAfterEdit())
    c.command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"axes", {axes[0], axes[1], axes[2]}}});
  float ex[2] = {float(m.shape.e1), float(m.shape.e2)};
  ImGui::DragFloat2("exponents", ex, 0.01f, float(implicit::kMinExponent), float(implicit::kMaxExponent), "%.2f");
  if (ImGui::IsItemDeactivatedAfterEdit())
    c.command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"exponents", {ex[0], ex[1]}}});
}

// The soft object's threshold and keys (centre, radius, weight), each removable, and a new key.
void blobby_shape(Context& c, const model::Muscle& m) {
  auto keys_json = [&](size_t skip) {
    json keys = json::array();
    for (size_t k = 0; k < m.blobby.keys.size(); ++k)
      if (k != skip) {
        const auto& b = m.blobby.keys[k];
        keys.push_back({{"centre", {b.centre.x(), b.centre.y(), b.centre.z()}}, {"radius", b.radius}, {"weight", b.weight}});
      }
    return keys;
  };
  float th = float(m.blobby.threshold);
  ImGui::SliderFloat("threshold", &th, 0.01f, 0.99f, "%.2f");
  if (ImGui::IsItemDeactivatedAfterEdit()) c.command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"threshold", th}});
  for (size_t k = 0; k < m.blobby.keys.size(); ++k) {
    ImGui::PushID(int(k));
    const auto& b = m.blobby.keys[k];
    float c3[3] = {float(b.centre.x()), float(b.centre.y()), float(b.centre.z())};
    float rw[2] = {float(b.radius), float(b.weight)};
    ImGui::Text("key %zu", k);
    ImGui::SameLine();
    const bool remove = m.blobby.keys.size() > 1 && ImGui::SmallButton("remove");
    ImGui::DragFloat3("centre", c3, 0.001f, -2.0f, 2.0f, "%.3f m");
    bool edited = ImGui::IsItemDeactivatedAfterEdit();
    ImGui::DragFloat2("radius, weight", rw, 0.001f, 0.001f, 10.0f, "%.3f");
    edited = edited || ImGui::IsItemDeactivatedAfterEdit();
    if (remove) {
      c.command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"keys", keys_json(k)}});
    } else if (edited) {
      json keys = keys_json(size_t(-1));
      keys[k] = {{"centre", {c3[0], c3[1], c3[2]}}, {"radius", rw[0]}, {"weight", rw[1]}};
      c.command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"keys", keys}});
    }
    ImGui::PopID();
  }
  if (ImGui::Button("Add key")) {
    json keys = keys_json(size_t(-1));
    const auto& b = m.blobby.keys.back();
    keys.push_back({{"centre", {b.centre.x() + 0.5 * b.radius, b.centre.y(), b.centre.z()}},
                    {"radius", b.radius}, {"weight", b.weight}});
    c.command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"keys", keys}});
  }
}

void placement(Context& c, const model::Muscle& m) {
  float pos[3] = {float(m.position.x()), float(m.position.y()), float(m.position.z())};
  ImGui::DragFloat3("position", pos, 0.001f, -2.0f, 2.0f, "%.3f m");
  if (ImGui::IsItemDeactivatedAfterEdit())
    c.command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"position", {pos[0], pos[1], pos[2]}}});
  float rot[3] = {float(m.rotation.x()), float(m.rotation.y()), float(m.rotation.z())};
  ImGui::DragFloat3("rotation", rot, 0.5f, -360.0f, 360.0f, "%.1f deg");
  if (ImGui::IsItemDeactivatedAfterEdit())
    c.command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"rotation", {rot[0], rot[1], rot[2]}}});
  ImGui::TextDisabled("Shift-drag in the view moves the muscle");
}

// The sculpt brush: the same widgets in the same places whatever was sculpted or picked, so the
// panel does not re-lay out when a stroke lands.
void brushes(Context& c, const model::Muscle&) {
  SculptBrush& b = c.view.sculpt;
  ImGui::Checkbox("sculpt mode (S): left drag on this muscle", &b.on);
  static const char* kBrushes[] = {"draw", "carve", "inflate", "deflate", "smooth", "flatten",
                                   "pinch", "crease", "grab", "add", "subtract"};
  static const char* kFalloffs[] = {"smooth", "sphere", "sharp", "constant"};
  combo("brush", b.brush, kBrushes, int(std::size(kBrushes)));
  combo("falloff", b.falloff, kFalloffs, int(std::size(kFalloffs)));
  float radius = float(b.radius), strength = float(b.strength);
  if (ImGui::SliderFloat("radius ([ ])", &radius, 0.002f, 0.2f, "%.3f m")) b.radius = radius;
  if (ImGui::SliderFloat("strength", &strength, 0.05f, 1.0f)) b.strength = strength;
  ImGui::Checkbox("x", &b.x);
  ImGui::SameLine();
  ImGui::Checkbox("y", &b.y);
  ImGui::SameLine();
  ImGui::Checkbox("z", &b.z);
  ImGui::SameLine();
  ImGui::Checkbox("mirror (l_/r_)", &b.mirror);
  if (b.last)
    ImGui::Text("last stroke at (%.3f, %.3f, %.3f) m; Shift inverts", b.last->x(), b.last->y(), b.last->z());
  else
    ImGui::Text("no stroke yet; Shift inverts");
}

}  // namespace

void muscle_properties(Context& c) {
  const auto& m = c.scene().muscles[size_t(c.view.muscle)];
  ImGui::Text("muscle %s (%s) on %s", m.name.c_str(), m.kind == model::MuscleKind::blobby ? "blobby" : "superquadric",
              m.link.c_str());
  brushes(c, m);
  // The shape's widgets stay where they are when a stroke lands (the panel does not re-lay
  // out), greyed: a sculpted muscle's shape is its level set.
  if (m.sculpted) ImGui::TextDisabled("shape: sculpted level set (below: its origin)");
  else ImGui::TextDisabled("shape: %s (a stroke makes it a level set)", m.kind == model::MuscleKind::blobby ? "soft object" : "superquadric");
  ImGui::BeginDisabled(bool(m.sculpted));
  if (m.kind == model::MuscleKind::superquadric) superquadric_shape(c, m);
  if (m.kind == model::MuscleKind::blobby) blobby_shape(c, m);
  ImGui::EndDisabled();
  placement(c, m);
  if (ImGui::Button("Delete muscle")) delete_selection(c);
}

}  // namespace leman::app
