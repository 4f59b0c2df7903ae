#include "rig/skeleton.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <unordered_map>

#include "core/error.h"

namespace leman::model {

Mat3 axis_rotation_deg(char axis, double deg) {
  const double r = deg * M_PI / 180.0;
  const Vec3 a = axis == 'x' ? Vec3::UnitX() : axis == 'y' ? Vec3::UnitY() : Vec3::UnitZ();
  return Eigen::AngleAxisd(r, a).toRotationMatrix();
}

Mat3 euler_xyz_deg(const Vec3& deg) {
  return axis_rotation_deg('x', deg.x()) * axis_rotation_deg('y', deg.y()) *
         axis_rotation_deg('z', deg.z());
}

Vec3 euler_xyz_deg_of(const Mat3& R, const Vec3& near) {
  const Vec3 a = R.eulerAngles(0, 1, 2) * (180.0 / M_PI);
  const Vec3 b(a.x() + 180, 180 - a.y(), a.z() + 180);
  auto wrap = [](Vec3 v) {
    for (int i = 0; i < 3; ++i) v[i] = std::remainder(v[i], 360.0);
    return v;
  };
  auto dist = [&](const Vec3& v) {
    double t = 0;
    for (int i = 0; i < 3; ++i) t += std::abs(std::remainder(v[i] - near[i], 360.0));
    return t;
  };
  return dist(wrap(a)) <= dist(wrap(b)) ? wrap(a) : wrap(b);
}

struct Skeleton::NameIndex {
  std::unordered_map<std::string, int> of;
};

Skeleton& Skeleton::operator=(const Skeleton& o) {
  if (this != &o) {
    joints = o.joints;
    std::atomic_store(&index_, std::shared_ptr<const NameIndex>());
  }
  return *this;
}

Skeleton& Skeleton::operator=(Skeleton&& o) noexcept {
  joints = std::move(o.joints);
  std::atomic_store(&index_, std::shared_ptr<const NameIndex>());
  return *this;
}

std::shared_ptr<const Skeleton::NameIndex> Skeleton::build_index() const {
  auto idx = std::make_shared<NameIndex>();
  idx->of.reserve(joints.size());
  for (size_t i = 0; i < joints.size(); ++i) idx->of.emplace(joints[i].name, int(i));  // the first of a name
  std::atomic_store(&index_, std::shared_ptr<const NameIndex>(idx));
  return idx;
}

int Skeleton::find(const std::string& name) const {
  if (joints.size() <= 16) {  // a small skeleton: a scan is as quick as hashing the name
    for (size_t i = 0; i < joints.size(); ++i)
      if (joints[i].name == name) return int(i);
    return -1;
  }
  std::shared_ptr<const NameIndex> idx = std::atomic_load(&index_);
  if (!idx) idx = build_index();
  const auto it = idx->of.find(name);
  if (it != idx->of.end() && size_t(it->second) < joints.size() && joints[size_t(it->second)].name == name)
    return it->second;
  // Not where the index says (a joint renamed, added or removed since it was built): scan, and
  // index again when the name is there after all.
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) {
      build_index();
      return int(i);
    }
  return -1;
}

int Skeleton::dof_count() const {
  int n = 0;
  for (const auto& j : joints) n += int(j.dofs.size());
  return n;
}

int Skeleton::dof_offset(int joint) const {
  int n = 0;
  for (int i = 0; i < joint; ++i) n += int(joints[size_t(i)].dofs.size());
  return n;
}

Pose Skeleton::rest_pose() const {
  Pose p;
  p.dofs = VecX::Zero(dof_count());
  clamp(p);
  return p;
}

void Skeleton::clamp(Pose& pose) const {
  int k = 0;
  for (const auto& j : joints)
    for (const auto& d : j.dofs) {
      pose.dofs[k] = std::clamp(pose.dofs[k], d.min_deg, d.max_deg);
      ++k;
    }
}

std::vector<Iso3> Skeleton::forward(const Pose& pose) const {
  check(pose.dofs.size() == dof_count(), "forward kinematics: pose has " +
                                             std::to_string(pose.dofs.size()) + " DOFs, skeleton " +
                                             std::to_string(dof_count()));
  std::vector<Iso3> world(joints.size());
  int k = 0;
  for (size_t i = 0; i < joints.size(); ++i) {
    const Joint& j = joints[i];
    Iso3 local = Iso3::Identity();
    local.translation() = j.offset + (j.translate ? pose.root : Vec3::Zero());
    Mat3 r = euler_xyz_deg(j.rest_rotation);
    for (const auto& d : j.dofs) r = r * axis_rotation_deg(d.axis, pose.dofs[k++]);
    local.linear() = r;
    world[i] = j.parent < 0 ? local : world[size_t(j.parent)] * local;
  }
  return world;
}

void Skeleton::validate() const {
  check(!joints.empty(), "skeleton: at least one joint is required");
  std::set<std::string> names;
  for (size_t i = 0; i < joints.size(); ++i) {
    const Joint& j = joints[i];
    check(!j.name.empty(), "skeleton: joint " + std::to_string(i) + " has an empty name");
    check(names.insert(j.name).second, "skeleton: joint name '" + j.name + "' is used twice");
    check(j.parent < int(i), "skeleton: joint '" + j.name + "' must come after its parent");
    check(j.parent >= 0 || i == 0, "skeleton: only the first joint may be the root ('" + j.name +
                                       "' has no parent)");
    check(!j.translate || j.parent < 0, "skeleton: only the root may translate ('" + j.name + "')");
    check(j.dofs.size() <= 3, "skeleton: joint '" + j.name + "' has more than 3 DOFs");
    for (const auto& d : j.dofs) {
      check(d.axis == 'x' || d.axis == 'y' || d.axis == 'z',
            "skeleton: joint '" + j.name + "' DOF axis must be x, y or z");
      check(d.min_deg <= d.max_deg, "skeleton: joint '" + j.name + "' DOF limits are reversed");
    }
  }
}

}  // namespace leman::model
