// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// Fitting a rotation to a joint's own DOFs: how motion from other tools (a BVH take, a model
// file's animation) becomes LEMAN key postures.
#pragma once
#include <vector>

#include "rig/skeleton.h"

namespace leman::model {

/// The joint's DOF values (degrees, within its limits) whose rotation product R_dof1 R_dof2 ...
/// is closest to R (Frobenius), starting from `start` (one value per DOF, e.g. the previous
/// key's): for three distinct axes the two closed-form Euler solutions, each turned by whole
/// turns to lie nearest `start`, seed it; Gauss-Newton then polishes within the limits.
std::vector<double> fit_dofs(const Joint& joint, const Mat3& R, std::vector<double> start);

/// The same joint with every DOF limit widened to [lo, hi] (degrees), e.g. for fitting a motion
/// before its range is known.
Joint with_limits(Joint joint, double lo, double hi);

}  // namespace leman::model
