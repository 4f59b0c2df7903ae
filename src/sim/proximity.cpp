#include "sim/proximity.h"

#include <algorithm>
#include <cmath>

namespace leman::model {

// Ericson, "Real-Time Collision Detection" (2005), 5.1.5: the closest point of a triangle by the
// Voronoi region of p, with barycentric coordinates.
double point_triangle_distance2(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, Vec3& w) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    w = Vec3(1, 0, 0);
    return ap.squaredNorm();
  }
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) {
    w = Vec3(0, 1, 0);
    return bp.squaredNorm();
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 - d3 != 0 ? d1 / (d1 - d3) : 0.0;
    w = Vec3(1 - v, v, 0);
    return (p - (a + v * ab)).squaredNorm();
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) {
    w = Vec3(0, 0, 1);
    return cp.squaredNorm();
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double u = d2 - d6 != 0 ? d2 / (d2 - d6) : 0.0;
    w = Vec3(1 - u, 0, u);
    return (p - (a + u * ac)).squaredNorm();
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double den = (d4 - d3) + (d5 - d6);
    const double u = den != 0 ? (d4 - d3) / den : 0.0;
    w = Vec3(0, 1 - u, u);
    return (p - (b + u * (c - b))).squaredNorm();
  }
  const double den = va + vb + vc;
  if (!(std::abs(den) > 0)) {  // degenerate triangle: the nearest of its edges
    double s, t, best = 1e300;
    const Vec3* v[3] = {&a, &b, &c};
    for (int e = 0; e < 3; ++e) {
      const double d = edge_edge_distance2(p, p, *v[e], *v[(e + 1) % 3], s, t);
      if (d < best) {
        best = d;
        w = Vec3::Zero();
        w[e] = 1 - t;
        w[(e + 1) % 3] = t;
      }
    }
    return best;
  }
  const double v = vb / den, u = vc / den;
  w = Vec3(1 - v - u, v, u);
  return (p - (a + v * ab + u * ac)).squaredNorm();
}

// Ericson 5.1.9: closest points of two segments, clamped, with the degenerate cases.
double edge_edge_distance2(const Vec3& p1, const Vec3& q1, const Vec3& p2, const Vec3& q2, double& s, double& t) {
  const Vec3 d1 = q1 - p1, d2 = q2 - p2, r = p1 - p2;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  constexpr double kTiny = 1e-30;
  if (a <= kTiny && e <= kTiny) {
    s = t = 0;
    return r.squaredNorm();
  }
  if (a <= kTiny) {
    s = 0;
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= kTiny) {
      t = 0;
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2), den = a * e - b * b;
      s = den > kTiny * a * e ? std::clamp((b * f - c * e) / den, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1) {
        t = 1;
        s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  return (p1 + s * d1 - (p2 + t * d2)).squaredNorm();
}

double pair_distance(PairKind kind, const Vec3 x[4]) {
  if (kind == PairKind::point_triangle) {
    Vec3 w;
    return std::sqrt(point_triangle_distance2(x[0], x[1], x[2], x[3], w));
  }
  double s, t;
  return std::sqrt(edge_edge_distance2(x[0], x[1], x[2], x[3], s, t));
}

double time_of_impact(PairKind kind, const Vec3 x_in[4], const Vec3 d_in[4], double xi, int max_iterations) {
  // Relative motion only: the pair's common translation cannot bring it closer.
  const Vec3 mean = 0.25 * (d_in[0] + d_in[1] + d_in[2] + d_in[3]);
  Vec3 d[4], x[4];
  for (int i = 0; i < 4; ++i) {
    d[i] = d_in[i] - mean;
    x[i] = x_in[i];
  }
  // A bound on how fast the distance can shrink per unit of t.
  const double lp = kind == PairKind::point_triangle
                        ? d[0].norm() + std::max({d[1].norm(), d[2].norm(), d[3].norm()})
                        : std::max(d[0].norm(), d[1].norm()) + std::max(d[2].norm(), d[3].norm());
  double dist = pair_distance(kind, x);
  if (!(dist > xi)) return 0.0;
  if (lp <= 0) return 1.0;
  constexpr double s = 0.1;  // stop once the gap is a tenth of what it was
  const double g = s * (dist - xi);
  double t = 0, step = (1 - s) * (dist - xi) / lp;
  for (int it = 0; it < max_iterations; ++it) {
    for (int i = 0; i < 4; ++i) x[i] += step * d[i];
    dist = pair_distance(kind, x);
    if (t > 0 && dist - xi < g) return t;
    t += step;
    if (t >= 1) return 1.0;
    // Moving this far more cannot close what is left of the gap: the distance shrinks at most by
    // lp per unit of t.
    step = 0.9 * (dist - xi) / lp;
    if (!(step > 0)) return t;
  }
  return t;
}

}  // namespace leman::model
