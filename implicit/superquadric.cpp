#include "implicit/superquadric.h"

#include <cmath>

namespace leman::implicit {
namespace {

double signed_pow(double base, double e) {
  return std::copysign(std::pow(std::abs(base), e), base);
}

double beta(double a, double b) { return std::exp(std::lgamma(a) + std::lgamma(b) - std::lgamma(a + b)); }

}  // namespace

double inside_outside(const Superquadric& s, const Vec3& p) {
  const double x = std::pow(std::abs(p.x() / s.axes.x()), 2.0 / s.e2);
  const double y = std::pow(std::abs(p.y() / s.axes.y()), 2.0 / s.e2);
  const double z = std::pow(std::abs(p.z() / s.axes.z()), 2.0 / s.e1);
  return std::pow(x + y, s.e2 / s.e1) + z;
}

double radial_distance(const Superquadric& s, const Vec3& p) {
  const double r = p.norm();
  if (r < 1e-12) {
    // At the centre the ray length is the smallest semi-axis direction's; any direction works
    // for a seed field, take the smallest axis.
    return -s.axes.minCoeff();
  }
  // G = F^(e1/2) is homogeneous of degree 1, so the surface along the ray sits at r / G.
  const double g = std::pow(inside_outside(s, p), s.e1 / 2.0);
  return r - r / g;
}

Vec3 surface_point(const Superquadric& s, double eta, double omega) {
  const double ce = signed_pow(std::cos(eta), s.e1), se = signed_pow(std::sin(eta), s.e1);
  const double cw = signed_pow(std::cos(omega), s.e2), sw = signed_pow(std::sin(omega), s.e2);
  return Vec3(s.axes.x() * ce * cw, s.axes.y() * ce * sw, s.axes.z() * se);
}

double volume(const Superquadric& s) {
  // Jaklic, Leonardis & Solina, "Segmentation and Recovery of Superquadrics", eq. 2.60.
  return 2.0 * s.axes.prod() * s.e1 * s.e2 * beta(s.e1 / 2.0 + 1.0, s.e1) *
         beta(s.e2 / 2.0, s.e2 / 2.0);
}

}  // namespace leman::implicit
