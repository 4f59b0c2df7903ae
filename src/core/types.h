// core/: what every module shares - Eigen aliases, errors, progress and cancel, atomic files. It
// uses Eigen only. Positions are row-major N x 3 so a solver can view them as one flat vector.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace leman {

using Vec3 = Eigen::Vector3d;
using Vec3f = Eigen::Vector3f;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Iso3 = Eigen::Isometry3d;
using Aff3 = Eigen::Affine3d;  ///< rigid or deforming placement (spanning muscles stretch)
using Positions = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Triangles = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;
using VecX = Eigen::VectorXd;
using VecXi = Eigen::VectorXi;

/// Axis-aligned box in world units; empty when min > max.
struct Box3 {
  Vec3 min = Vec3::Constant(1e300);
  Vec3 max = Vec3::Constant(-1e300);
  bool empty() const { return (min.array() > max.array()).any(); }
  void extend(const Vec3& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
  void extend(const Box3& b) {
    if (b.empty()) return;
    extend(b.min);
    extend(b.max);
  }
  bool contains(const Vec3& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
  Box3 padded(double r) const {
    Box3 b = *this;
    b.min.array() -= r;
    b.max.array() += r;
    return b;
  }
};

}  // namespace leman
