#include "rig/rig.h"

#include <algorithm>
#include <cmath>

namespace leman::model {

std::vector<Aff3> Rig::muscle_transforms(const std::vector<Iso3>& joints,
                                         const std::vector<double>* activations) const {
  std::vector<Aff3> out(muscle_link.size());
  for (size_t i = 0; i < out.size(); ++i) {
    const Iso3& link = joints[size_t(muscle_link[i])];
    if (!muscle_span[i]) {
      out[i] = Aff3(link * muscle_local[i]);
      continue;
    }
    const SpanRig& sp = *muscle_span[i];
    const Vec3 o = link * sp.origin_local;
    const Vec3 ins = joints[size_t(sp.insertion_link)] * sp.insertion_local;
    const double len = std::max((ins - o).norm(), 1e-6);
    const Vec3 axis = (ins - o) / len;
    // Carry the rest frame with the origin link, then turn its axis onto the current one.
    const Mat3 follow = link.linear() * sp.rest_origin_link.linear().transpose();
    const Mat3 turn = Eigen::Quaterniond::FromTwoVectors(follow * sp.rest_axis, axis).toRotationMatrix();
    const double act = activations && i < activations->size() ? (*activations)[i] : sp.activation;
    const double lambda = std::max(len / sp.rest_length * (1.0 - 0.25 * act), 0.05);
    const Mat3 along = axis * axis.transpose();
    const Mat3 stretch = lambda * along + (Mat3::Identity() - along) / std::sqrt(lambda);
    const Mat3 R = turn * follow;
    Aff3 a = Aff3::Identity();
    a.linear() = stretch * R * sp.rest_frame.linear();
    a.translation() = o + stretch * R * (sp.rest_frame.translation() - sp.rest_origin);
    out[i] = a;
  }
  return out;
}

Vec3 Rig::anchor_at(long i, const std::vector<Iso3>& joints) const {
  const size_t a = size_t(skin.anchor_link[i]);
  const Vec3 local = skin.anchor_local.row(i);
  const AnchorBlend& b = anchor_blend;
  if (b.other.size() != skin.anchor_link.size() || b.other[i] < 0 || b.rest_joints.size() != joints.size())
    return joints[a] * local;
  // The centre of the joint moves with both links: turning the rest point about it by either
  // link's rotation from rest is where that link alone puts it, and a slerp of the two rotations
  // goes smoothly from one to the other (dual-quaternion skinning of a pure rotation).
  const size_t o = size_t(b.other[i]), c = size_t(b.joint[i]);
  const std::vector<Iso3>& rest = b.rest_joints;
  const Eigen::Quaterniond qa(Mat3(joints[a].linear() * rest[a].linear().transpose()));
  const Eigen::Quaterniond qo(Mat3(joints[o].linear() * rest[o].linear().transpose()));
  return joints[c].translation() + qa.slerp(b.weight[i], qo) * (rest[a] * local - rest[c].translation());
}

bool Rig::side_plane(size_t c, const std::vector<Iso3>& joints, Vec3& centre, Vec3& normal) const {
  const AnchorBlend& b = anchor_blend;
  if (b.rest_joints.size() != joints.size() || c >= b.axis.size() || b.parent[c] < 0 || b.axis[c].isZero()) return false;
  const size_t p = size_t(b.parent[c]);
  const std::vector<Iso3>& rest = b.rest_joints;
  // Each link turns the rest bone direction its own way; the plane halfway between them splits
  // the bend in two (at a straight joint it is the rest plane). Bends stay short of 180 degrees
  // (the joint limits), where the two would cancel.
  const Vec3 np = joints[p].linear() * (rest[p].linear().transpose() * b.axis[c]);
  const Vec3 nc = joints[c].linear() * (rest[c].linear().transpose() * b.axis[c]);
  const Vec3 sum = np + nc;
  const double len = sum.norm();
  if (len < 1e-6) return false;
  centre = joints[c].translation();
  normal = sum / len;
  return true;
}

implicit::UnionQuery Rig::muscles_at(const std::vector<Iso3>& joints,
                                     const std::vector<double>* activations) const {
  const auto xf = muscle_transforms(joints, activations);
  std::vector<implicit::Placed> placed;
  for (size_t i = 0; i < muscle_sets.size(); ++i) placed.push_back({muscle_sets[i], xf[i]});
  return implicit::UnionQuery(std::move(placed));
}

namespace {

// Eigen's == needs equal sizes; different sizes are simply different.
template <class A>
bool same(const A& a, const A& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && a == b;
}

}  // namespace

bool SkinRest::operator==(const SkinRest& o) const {
  return same(mesh.vertices, o.mesh.vertices) && same(mesh.triangles, o.mesh.triangles) &&
         same(area, o.area) && same(fat, o.fat) && same(tissue_stiffness, o.tissue_stiffness) &&
         same(tissue_damping, o.tissue_damping) && same(anchor_link, o.anchor_link) &&
         same(anchor_local, o.anchor_local) && same(pin_link, o.pin_link) && same(pin_local, o.pin_local);
}

}  // namespace leman::model
