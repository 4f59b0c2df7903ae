// What the view draws each frame: the simulated skin over the placed muscles, bones and joints,
// the optional layer overlays (tissue anchors, fat), the tools' overlays and the selection mark.
#pragma once
#include <memory>
#include <vector>

#include "app/viewer/context.h"
#include "app/viewer/tools/tool.h"
#include "ui/renderer.h"

namespace leman::app {

/// The scene as seen now. `active` is the tool dragging (or null); every tool draws its overlay.
ui::SceneView scene_view(const Context& c, const std::vector<std::unique_ptr<Tool>>& tools, const Tool* active);

/// The muscles placed for this frame, with the dragging tool's preview.
std::vector<Aff3> placed_muscles(const Context& c, const Tool* active);

}  // namespace leman::app
