// The modeler's panels (Dear ImGui windows), one file each. A panel draws the session and the
// view state and asks for commands; it keeps no state of its own beyond its widgets'.
#pragma once
#include <string>

#include "app/viewer/context.h"

namespace leman::app {

/// Every panel, menu and popup of one frame, in drawing order.
void draw_panels(Context& c);

void main_menu(Context& c);
void outliner(Context& c);
void properties(Context& c);
void joint_properties(Context& c);
void muscle_properties(Context& c);
void skin_properties(Context& c);
void paint_brush(Context& c);
void timeline(Context& c);
void simulation_panel(Context& c);
void messages(Context& c);
void popups(Context& c);

/// A combo box over `names` whose choice is the string `value`; true when it changed.
bool combo(const char* label, std::string& value, const char* const* names, int count);

}  // namespace leman::app
