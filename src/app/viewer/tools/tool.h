// A tool owns one interaction in the view: a press picks it, the drag that follows is its, and
// the release commits what it did as one command. It never edits the document itself, and it
// draws its own overlay. A new tool is one file defining make_<name>_tool() and one line in
// tool_list.inc; the list's order is the order tools are offered a press.
#pragma once
#include <memory>
#include <vector>

#include "app/viewer/context.h"
#include "ui/gizmo.h"

namespace leman::app {

/// A mouse press or release in the view, with the modifiers held.
struct PointerEvent {
  int button = 0;  ///< 0 left, 1 right, 2 middle
  bool shift = false, ctrl = false, alt = false;
  double x = 0, y = 0;  ///< window pixels, y down
};

class Tool {
 public:
  virtual ~Tool() = default;
  virtual const char* name() const = 0;
  /// A press in the view (no panel under the mouse): true when this tool takes the drag.
  virtual bool on_press(Context& c, const PointerEvent& e) = 0;
  /// The mouse moved by (dx, dy) pixels while this tool drags; c.input has the new position.
  virtual void on_drag(Context&, double /*dx*/, double /*dy*/) {}
  /// Once a frame while this tool drags, after the frame's input (work that goes on without
  /// pointer motion).
  virtual void on_frame(Context&) {}
  /// The drag ends: commit it (one command) or, for a click, act on it.
  virtual void on_release(Context&, const PointerEvent&) {}
  /// While this tool drags: where the muscles show (a preview of what the release commits).
  virtual void place_muscles(const Context&, std::vector<Aff3>&) const {}
  /// While this tool drags: where the joints show.
  virtual void place_joints(const Context&, std::vector<Iso3>&) const {}
  /// Lines over everything (handles, cursors). `active`: this tool drags; `dragging`: some
  /// tool does.
  virtual void draw_overlay(const Context&, bool /*active*/, bool /*dragging*/, std::vector<ui::GizmoLine>&) const {}
};

/// Appends `lines` to `out`.
inline void append(std::vector<ui::GizmoLine>& out, const std::vector<ui::GizmoLine>& lines) {
  out.insert(out.end(), lines.begin(), lines.end());
}

/// A brush's cursor: a circle of `radius` in the surface's tangent plane at `at` (unit `normal`),
/// lifted off it a little, and a tick along the normal.
void brush_circle(const Vec3& at, const Vec3& normal, double radius, const Eigen::Vector4f& colour,
                  std::vector<ui::GizmoLine>& out);

/// Every tool, in the order they are offered a press (tool_list.inc).
std::vector<std::unique_ptr<Tool>> make_tools();

}  // namespace leman::app
