// The kinematic skeleton: a joint tree with rest offsets, 0-3 rotational DOFs with limits per
// joint, an optionally translating root, and forward kinematics.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "core/types.h"

namespace leman::model {

/// One rotational degree of freedom about a local axis, limits in degrees.
struct Dof {
  char axis = 'z';  ///< 'x', 'y' or 'z' (the joint's local frame)
  double min_deg = -180;
  double max_deg = 180;
  bool operator==(const Dof& o) const {
    return axis == o.axis && min_deg == o.min_deg && max_deg == o.max_deg;
  }
};

struct Joint {
  std::string name;
  int parent = -1;                    ///< index into Skeleton::joints; parents come first
  Vec3 offset = Vec3::Zero();         ///< rest offset from the parent joint (m), in the parent frame
  Vec3 rest_rotation = Vec3::Zero();  ///< XYZ Euler angles (degrees), applied before the DOFs
  std::vector<Dof> dofs;              ///< applied in order after the rest rotation
  bool translate = false;             ///< root only: the root translation moves this joint
  bool operator==(const Joint& o) const {
    return name == o.name && parent == o.parent && offset == o.offset &&
           rest_rotation == o.rest_rotation && dofs == o.dofs && translate == o.translate;
  }
};

/// Values of every DOF (degrees, in joint order then DOF order) and the root translation (m).
struct Pose {
  VecX dofs;
  Vec3 root = Vec3::Zero();
  bool operator==(const Pose& o) const { return dofs == o.dofs && root == o.root; }
};

class Skeleton {
 public:
  std::vector<Joint> joints;

  Skeleton() = default;
  // Copies take the joints; the name index is built again when first needed.
  Skeleton(const Skeleton& o) : joints(o.joints) {}
  Skeleton(Skeleton&& o) noexcept : joints(std::move(o.joints)) {}
  Skeleton& operator=(const Skeleton& o);
  Skeleton& operator=(Skeleton&& o) noexcept;

  /// Index of the joint named `name`, or -1. Constant time (a name index, built on first use and
  /// checked against the joint it names, so joints renamed or added since are still found);
  /// names are unique in a valid skeleton. Safe to call from several threads.
  int find(const std::string& name) const;
  /// Total number of DOFs and the index of joint j's first DOF in Pose::dofs.
  int dof_count() const;
  int dof_offset(int joint) const;
  /// The rest pose: every DOF at 0 clamped into its limits, no root translation.
  Pose rest_pose() const;
  /// Clamps every DOF of `pose` into its joint limits.
  void clamp(Pose& pose) const;
  /// World transform of every joint (forward kinematics):
  /// W_j = W_parent * T(offset [+ root]) * R_rest * R_dof1 * R_dof2 * R_dof3.
  std::vector<Iso3> forward(const Pose& pose) const;
  /// Throws Error if parents are not earlier joints, names repeat, or DOF data is invalid.
  void validate() const;
  bool operator==(const Skeleton& o) const { return joints == o.joints; }

 private:
  struct NameIndex;
  std::shared_ptr<const NameIndex> build_index() const;
  mutable std::shared_ptr<const NameIndex> index_;  // read and replaced with std::atomic_load/store
};

/// Rotation from XYZ Euler angles in degrees: Rx * Ry * Rz.
Mat3 euler_xyz_deg(const Vec3& deg);
/// XYZ Euler angles (degrees) of rotation R, each in (-180, 180]: of the two solutions, the one
/// nearest `near` (so a small turn gives small changes).
Vec3 euler_xyz_deg_of(const Mat3& R, const Vec3& near = Vec3::Zero());
/// Rotation by `deg` degrees about the local axis 'x', 'y' or 'z'.
Mat3 axis_rotation_deg(char axis, double deg);

}  // namespace leman::model
