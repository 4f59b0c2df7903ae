// Orbit camera (y up) for the viewer and offscreen renders: view and projection matrices and
// framing a bounding box.
#pragma once
#include "core/types.h"

namespace leman::ui {

struct Camera {
  Vec3 target = Vec3::Zero();  ///< orbit centre, world units
  double distance = 1;         ///< eye to target, world units
  double yaw_deg = 0;          ///< rotation about +y; 0 looks from +z towards -z
  double pitch_deg = 0;        ///< elevation; positive looks down from above
  double fov_deg = 35;         ///< vertical field of view
  double radius = 0;  ///< scene bounding radius for near/far (world units); 0 = from distance

  /// World-to-eye matrix (right-handed, eye looks down -z).
  Mat4 view() const;
  /// OpenGL clip matrix for width/height `aspect`; near/far bracket the scene around the target.
  Mat4 projection(double aspect) const;
  /// Eye position in world units.
  Vec3 eye() const;
  /// Camera looking at the centre of `box` from the given angles, far enough that the whole box
  /// fits a square view with a small margin. Throws Error if the box is empty.
  static Camera framing(const Box3& box, double yaw_deg = 20, double pitch_deg = 15);
};

}  // namespace leman::ui
