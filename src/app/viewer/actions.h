// The modeler's actions that keys, menus, panels, tools and messages share: selecting and
// picking, playing and keying, framing the camera, opening a scene.
#pragma once
#include <string>

#include "app/viewer/context.h"

namespace leman::app {

/// Selects a joint, a muscle (and its link's joint), a skin vertex, or nothing.
void select(Context& c, Selection s, int index);
/// What a click at mouse pixel (mx, my) selects: joints, then bones (both drawn over everything;
/// a bone selects the joint whose link it is), then the nearest visible skin or muscle surface.
void pick(Context& c, double mx, double my);

void toggle_play(Context& c);
/// Keys the posture shown at the timeline's time.
void add_key(Context& c);
/// A posture as one set_pose command; the document's posture is then shown.
void commit_pose(Context& c, const model::Pose& p);
/// Removes the selected muscle or joint (not the root).
void delete_selection(Context& c);

/// The camera frames the selection (a joint with its bones, a muscle, a skin vertex and its
/// surroundings), or everything when nothing is selected; it keeps its direction.
void frame_selection(Context& c);
/// The camera frames the skeleton and the skin.
void frame_all(Context& c);

/// Opens the scene at `path`: the view starts afresh on it (nothing selected, time 0, paused).
/// A scene that cannot be read is logged and the document stays.
void open_scene(Context& c, const std::string& path);
/// Takes the recovery file's scene as the document.
void recover(Context& c);

}  // namespace leman::app
