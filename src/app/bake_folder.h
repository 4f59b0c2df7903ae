// Reading a bake folder back: its bake.json's frame rate and count, and its frames' skins.
#pragma once
#include <string>

#include "rig/rig.h"

namespace leman::app {

/// A bake folder's frame rate and frame count (from bake.json), checked. Throws Error.
void read_bake_meta(const std::string& dir, double& fps, long& count);
/// Frame f's skin (DIR/skin_NNNN.obj), checked to be `rig`'s skin mesh; `scene` names the scene in
/// the error when it is not.
Positions read_baked_skin(const std::string& dir, long f, const model::Rig& rig, const std::string& scene);

}  // namespace leman::app
