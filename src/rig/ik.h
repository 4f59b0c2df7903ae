// Inverse kinematics: move a joint (the end effector) toward a world target by changing the DOFs
// of the joints above it, within their limits (damped least squares).
#pragma once
#include "rig/skeleton.h"

namespace leman::model {

struct IkResult {
  double error = 0;     ///< distance left between the effector and the target (m)
  int iterations = 0;
};

/// Changes `pose` (the DOFs of `effector`'s ancestors, `chain` joints up, 0 = up to the root) so
/// that the effector's origin approaches `target`. Limits are respected; the root translation is
/// kept. Throws Error for a bad joint index.
IkResult solve_ik(const Skeleton& skeleton, Pose& pose, int effector, const Vec3& target, int chain = 0,
                  int max_iterations = 50);

}  // namespace leman::model
