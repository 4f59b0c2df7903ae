#include "app/viewer/tools/tool.h"

namespace leman::app {

#define LEMAN_TOOL(name) std::unique_ptr<Tool> make_##name##_tool();
#include "app/viewer/tools/tool_list.inc"
#undef LEMAN_TOOL

std::vector<std::unique_ptr<Tool>> make_tools() {
  std::vector<std::unique_ptr<Tool>> tools;
#define LEMAN_TOOL(name) tools.push_back(make_##name##_tool());
#include "app/viewer/tools/tool_list.inc"
#undef LEMAN_TOOL
  return tools;
}

}  // namespace leman::app
