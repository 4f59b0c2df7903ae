#include "rig/ik.h"

#include <Eigen/Dense>
#include <cmath>

#include "core/error.h"

namespace leman::model {

IkResult solve_ik(const Skeleton& sk, Pose& pose, int effector, const Vec3& target, int chain,
                  int max_iterations) {
  check(effector >= 0 && effector < int(sk.joints.size()), "ik: no joint " + std::to_string(effector));
  check(target.allFinite(), "ik: the target must be finite");
  // The DOFs that move the effector: those of its ancestors (not of the effector itself).
  std::vector<long> dofs;
  std::vector<std::pair<double, double>> limits;
  int depth = 0;
  for (int j = sk.joints[size_t(effector)].parent; j >= 0 && (chain <= 0 || depth < chain);
       j = sk.joints[size_t(j)].parent, ++depth)
    for (size_t d = 0; d < sk.joints[size_t(j)].dofs.size(); ++d) {
      dofs.push_back(sk.dof_offset(j) + long(d));
      limits.emplace_back(sk.joints[size_t(j)].dofs[d].min_deg, sk.joints[size_t(j)].dofs[d].max_deg);
    }
  IkResult r;
  auto effector_at = [&](const Pose& p) { return Vec3(sk.forward(p)[size_t(effector)].translation()); };
  Vec3 at = effector_at(pose);
  r.error = (target - at).norm();
  if (dofs.empty()) return r;
  const double lambda = 0.05;  // damping (m): stable near the reach limit and at singularities
  for (; r.iterations < max_iterations && r.error > 1e-5; ++r.iterations) {
    // Jacobian by central differences in degrees.
    Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, long(dofs.size()));
    const double h = 0.01;
    for (size_t c = 0; c < dofs.size(); ++c) {
      Pose a = pose, b = pose;
      a.dofs[dofs[c]] += h;
      b.dofs[dofs[c]] -= h;
      J.col(long(c)) = (effector_at(a) - effector_at(b)) / (2 * h) * (180.0 / M_PI);  // m per radian
    }
    const Vec3 e = target - at;
    const Eigen::Matrix3d JJt = J * J.transpose() + lambda * lambda * Eigen::Matrix3d::Identity();
    const Eigen::VectorXd step = J.transpose() * JJt.ldlt().solve(e) * (180.0 / M_PI);  // degrees
    // Take the step, halving it until it brings the effector closer (the chain is not linear).
    bool improved = false;
    for (double scale = 1.0; scale > 1e-3 && !improved; scale *= 0.5) {
      Pose next = pose;
      for (size_t c = 0; c < dofs.size(); ++c) {
        const double s = std::clamp(scale * step[long(c)], -20.0, 20.0);  // degrees per iteration
        next.dofs[dofs[c]] = std::clamp(pose.dofs[dofs[c]] + s, limits[c].first, limits[c].second);
      }
      const Vec3 now = effector_at(next);
      const double err = (target - now).norm();
      if (err < r.error - 1e-9) {
        pose = next;
        at = now;
        r.error = err;
        improved = true;
      }
    }
    if (!improved) break;  // at a limit or as close as the chain reaches
  }
  return r;
}

}  // namespace leman::model
