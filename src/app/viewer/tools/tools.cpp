#include "app/viewer/tools/tool.h"

#include <cmath>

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

void brush_circle(const Vec3& at, const Vec3& normal, double radius, const Eigen::Vector4f& colour,
                  std::vector<ui::GizmoLine>& out) {
  const Vec3& n = normal;
  const Vec3 t = (std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY()).cross(n).normalized();
  const Vec3 b = n.cross(t);
  const Vec3 centre = at + 0.002 * n;
  constexpr int kSegments = 48;
  for (int k = 0; k < kSegments; ++k) {
    const double a0 = 2 * M_PI * k / kSegments, a1 = 2 * M_PI * (k + 1) / kSegments;
    out.push_back({centre + radius * (std::cos(a0) * t + std::sin(a0) * b),
                   centre + radius * (std::cos(a1) * t + std::sin(a1) * b), colour});
  }
  out.push_back({centre, centre + 0.3 * radius * n, colour});
}

}  // namespace leman::app
