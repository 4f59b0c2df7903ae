// The handles of the selection at the current posture: a muscle's rotate and scale handles, or a
// joint's rings (one per DOF). Drawn by the tools that drag them and answered to the socket.
#pragma once
#include <optional>

#include "app/viewer/context.h"
#include "ui/gizmo.h"

namespace leman::app {

/// The selected muscle's handles: its own axes (orthonormalised where a spanning muscle
/// stretches them); shapes that cannot take a scale have those handles off. Nothing when no
/// muscle is selected or the muscles are hidden.
std::optional<ui::Gizmo> muscle_gizmo(const Context& c);

/// The selected joint's rings: one per DOF (at most three) about that DOF's axis in the world at
/// the current posture, coloured by the axis it turns about. Nothing when no joint with DOFs is
/// selected or the bones are hidden.
std::optional<ui::Gizmo> joint_gizmo(const Context& c);

/// The selection's handles: the joint's rings for a joint, else the muscle's handles.
std::optional<ui::Gizmo> selection_gizmo(const Context& c);

/// The handle under the mouse while nothing drags and no panel has the mouse.
ui::Handle hovered_handle(const Context& c, const ui::Gizmo& g, bool dragging);
/// The handle of `g` under the pointer (none when it is over none), whatever the panels want.
ui::Handle handle_at_pointer(const Context& c, const ui::Gizmo& g);

}  // namespace leman::app
