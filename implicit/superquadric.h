// Barr superquadric fields in the muscle's own frame (no OpenVDB here: plain math, testable).
#pragma once
#include "core/types.h"

namespace leman::implicit {

/// Superquadric shape: semi-axes a1, a2, a3 (world units) along local x, y, z; exponents
/// e1 (north-south, along z) and e2 (east-west, in the xy plane), both in [kMinExponent, kMaxExponent].
struct Superquadric {
  Vec3 axes = Vec3(0.05, 0.05, 0.1);
  double e1 = 1.0;
  double e2 = 1.0;
};

constexpr double kMinExponent = 0.1;
constexpr double kMaxExponent = 2.0;

/// Barr's inside-outside function F = (|x/a1|^(2/e2) + |y/a2|^(2/e2))^(e2/e1) + |z/a3|^(2/e1):
/// F < 1 inside, 1 on the surface.
double inside_outside(const Superquadric& s, const Vec3& p);

/// Radial signed distance: |p| (1 - F^(-e1/2)), negative inside. Exact along rays from the centre
/// (and exact everywhere for a sphere); a good seed for rebuilding a true signed distance.
double radial_distance(const Superquadric& s, const Vec3& p);

/// Surface point for parameters eta in [-pi/2, pi/2] (latitude) and omega in [-pi, pi].
Vec3 surface_point(const Superquadric& s, double eta, double omega);

/// Closed-form volume of the solid: 2 a1 a2 a3 e1 e2 B(e1/2 + 1, e1) B(e2/2, e2/2).
double volume(const Superquadric& s);

}  // namespace leman::implicit
