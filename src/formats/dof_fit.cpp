#include "formats/dof_fit.h"

#include <cmath>

#include "core/error.h"

namespace leman::model {

std::vector<double> fit_dofs(const Joint& j, const Mat3& R, std::vector<double> theta) {
  check(theta.size() == j.dofs.size(), "fit_dofs: one start value per DOF");
  auto rot = [&](const std::vector<double>& th) {
    Mat3 r = Mat3::Identity();
    for (size_t k = 0; k < j.dofs.size(); ++k) r = r * axis_rotation_deg(j.dofs[k].axis, th[k]);
    return r;
  };
  auto residual = [&](const std::vector<double>& th) -> Eigen::Matrix<double, 9, 1> {
    const Mat3 d = rot(th) - R;
    return Eigen::Map<const Eigen::Matrix<double, 9, 1>>(d.data());  // copied before d goes
  };
  const size_t n = j.dofs.size();
  // Three distinct axes: the two closed-form Euler solutions, each turned by whole turns to lie
  // nearest the previous values, are the starting points; Gauss-Newton then polishes within limits.
  if (n == 3 && j.dofs[0].axis != j.dofs[1].axis && j.dofs[1].axis != j.dofs[2].axis) {
    auto idx = [](char a) { return a == 'x' ? 0 : a == 'y' ? 1 : 2; };
    const Vec3 e = R.eulerAngles(idx(j.dofs[0].axis), idx(j.dofs[1].axis), idx(j.dofs[2].axis)) * (180.0 / M_PI);
    const bool tait_bryan = j.dofs[0].axis != j.dofs[2].axis;
    const Vec3 alt = tait_bryan ? Vec3(e[0] + 180, 180 - e[1], e[2] + 180) : Vec3(e[0] + 180, -e[1], e[2] + 180);
    std::vector<double> best = theta;
    double best_cost = 1e300;
    for (const Vec3& c : {e, alt}) {
      std::vector<double> cand(3);
      double cost = 0;
      for (int k = 0; k < 3; ++k) {
        // The whole-turn copy within the limits nearest the previous value (or the least outside).
        double best_v = c[k], best_c = 1e300;
        for (int turns = -3; turns <= 3; ++turns) {
          const double v = c[k] + 360.0 * turns;
          const double over = std::max({0.0, j.dofs[size_t(k)].min_deg - v, v - j.dofs[size_t(k)].max_deg});
          const double cv = 1e3 * over + std::abs(v - theta[size_t(k)]);
          if (cv < best_c) {
            best_c = cv;
            best_v = v;
          }
        }
        cand[size_t(k)] = best_v;
        cost += best_c;
      }
      if (cost < best_cost) {
        best_cost = cost;
        best = cand;
      }
    }
    for (size_t k = 0; k < 3; ++k) best[k] = std::clamp(best[k], j.dofs[k].min_deg, j.dofs[k].max_deg);
    theta = best;
  }
  for (int it = 0; it < 20; ++it) {
    const Eigen::Matrix<double, 9, 1> r0 = residual(theta);
    if (r0.norm() < 1e-10) break;
    Eigen::MatrixXd J(9, long(n));
    for (size_t k = 0; k < n; ++k) {
      std::vector<double> a = theta, b = theta;
      a[k] += 1e-3;
      b[k] -= 1e-3;
      J.col(long(k)) = (residual(a) - residual(b)) / 2e-3;
    }
    const Eigen::VectorXd step =
        (J.transpose() * J + 1e-9 * Eigen::MatrixXd::Identity(long(n), long(n))).ldlt().solve(-J.transpose() * r0);
    std::vector<double> next = theta;
    for (size_t k = 0; k < n; ++k)
      next[k] = std::clamp(theta[k] + std::clamp(step[long(k)], -45.0, 45.0), j.dofs[k].min_deg, j.dofs[k].max_deg);
    if (residual(next).norm() >= r0.norm() - 1e-12) break;
    theta = next;
  }
  return theta;
}

Joint with_limits(Joint joint, double lo, double hi) {
  for (Dof& d : joint.dofs) {
    d.min_deg = lo;
    d.max_deg = hi;
  }
  return joint;
}

}  // namespace leman::model
