#include "implicit/blobby.h"

#include <cmath>

namespace leman::implicit {

double soft_falloff(double r, double radius) {
  if (r >= radius) return 0.0;
  const double q = (r / radius) * (r / radius);
  // Wyvill, McPheeters & Wyvill 1986, in powers of q = (r/R)^2.
  return 1.0 + q * (-22.0 / 9.0 + q * (17.0 / 9.0 - q * 4.0 / 9.0));
}

double blobby_field(const Blobby& b, const Vec3& p, Vec3* gradient) {
  double f = 0;
  if (gradient) gradient->setZero();
  for (const auto& k : b.keys) {
    const Vec3 d = p - k.centre;
    const double r2 = d.squaredNorm(), R2 = k.radius * k.radius;
    if (r2 >= R2) continue;
    const double q = r2 / R2;
    f += k.weight * (1.0 + q * (-22.0 / 9.0 + q * (17.0 / 9.0 - q * 4.0 / 9.0)));
    if (gradient) {
      // dC/dq = -22/9 + 34/9 q - 12/9 q^2, dq/dp = 2 d / R^2.
      const double dcdq = -22.0 / 9.0 + q * (34.0 / 9.0 - q * 12.0 / 9.0);
      *gradient += k.weight * dcdq * 2.0 / R2 * d;
    }
  }
  return f;
}

double blobby_seed(const Blobby& b, const Vec3& p, double clamp) {
  Vec3 g;
  const double f = blobby_field(b, p, &g);
  const double diff = b.threshold - f;  // > 0 outside
  const double gn = g.norm();
  if (gn < 1e-12) return diff > 0 ? clamp : -clamp;
  return std::clamp(diff / gn, -clamp, clamp);
}

double single_key_radius(double radius, double weight, double threshold) {
  if (weight <= threshold) return 0.0;
  // Solve w C(q) = T for q = (r/R)^2 in [0, 1] by bisection: C decreases monotonically.
  double lo = 0, hi = 1;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    const double c = 1.0 + mid * (-22.0 / 9.0 + mid * (17.0 / 9.0 - mid * 4.0 / 9.0));
    (weight * c > threshold ? lo : hi) = mid;
  }
  return radius * std::sqrt(0.5 * (lo + hi));
}

Box3 blobby_bounds(const Blobby& b) {
  Box3 box;
  for (const auto& k : b.keys) {
    box.extend(k.centre - Vec3::Constant(k.radius));
    box.extend(k.centre + Vec3::Constant(k.radius));
  }
  return box;
}

}  // namespace leman::implicit
