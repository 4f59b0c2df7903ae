// The modeler's tools, one line each, in the order they are offered a press: the first whose
// on_press takes it owns the drag. Each name is a make_<name>_tool() in tools/<name>_tool.cpp.
LEMAN_TOOL(sculpt)
LEMAN_TOOL(paint)
LEMAN_TOOL(muscle_handles)
LEMAN_TOOL(pose_rings)
LEMAN_TOOL(pull)
LEMAN_TOOL(ik)
LEMAN_TOOL(move)
LEMAN_TOOL(navigate)
