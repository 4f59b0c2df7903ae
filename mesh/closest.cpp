#include "mesh/closest.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace leman::mesh {
namespace {

constexpr int kLeafSize = 8;

double box_distance2(const Box3& b, const Vec3& p) {
  const Vec3 d = (b.min - p).cwiseMax(p - b.max).cwiseMax(0.0);
  return d.squaredNorm();
}

}  // namespace

Vec3 closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, Vec3& bary) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    bary = Vec3(1, 0, 0);
    return a;
  }
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) {
    bary = Vec3(0, 1, 0);
    return b;
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    bary = Vec3(1 - v, v, 0);
    return a + v * ab;
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) {
    bary = Vec3(0, 0, 1);
    return c;
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    bary = Vec3(1 - w, 0, w);
    return a + w * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    bary = Vec3(0, 1 - w, w);
    return b + w * (c - b);
  }
  const double denom = va + vb + vc;
  if (!(std::abs(denom) > 0)) {  // degenerate triangle: nearest corner
    const double da = ap.squaredNorm(), db = bp.squaredNorm(), dc = cp.squaredNorm();
    if (da <= db && da <= dc) {
      bary = Vec3(1, 0, 0);
      return a;
    }
    bary = db <= dc ? Vec3(0, 1, 0) : Vec3(0, 0, 1);
    return db <= dc ? b : c;
  }
  const double v = vb / denom, w = vc / denom;
  bary = Vec3(1 - v - w, v, w);
  return a + ab * v + ac * w;
}

ClosestPoint::ClosestPoint(const Positions& vertices, const Triangles& triangles)
    : v_(vertices), f_(triangles) {
  check(f_.rows() > 0 && v_.rows() > 0, "closest point: the mesh is empty");
  check(f_.minCoeff() >= 0 && f_.maxCoeff() < v_.rows(),
        "closest point: a triangle refers to a vertex that does not exist");
  const int n = int(f_.rows());
  order_.resize(size_t(n));
  std::vector<Vec3> centres(static_cast<size_t>(n));
  for (int t = 0; t < n; ++t) {
    order_[size_t(t)] = t;
    centres[size_t(t)] = (v_.row(f_(t, 0)) + v_.row(f_(t, 1)) + v_.row(f_(t, 2))).transpose() / 3.0;
  }
  nodes_.reserve(size_t(2 * n / kLeafSize + 2));
  build(0, n, centres);
}

int ClosestPoint::build(int begin, int end, std::vector<Vec3>& centres) {
  const int id = int(nodes_.size());
  nodes_.push_back({});
  Box3 box, cbox;
  for (int k = begin; k < end; ++k) {
    const int t = order_[size_t(k)];
    for (int c = 0; c < 3; ++c) box.extend(Vec3(v_.row(f_(t, c))));
    cbox.extend(centres[size_t(t)]);
  }
  nodes_[size_t(id)].box = box;
  if (end - begin <= kLeafSize) {
    nodes_[size_t(id)].begin = begin;
    nodes_[size_t(id)].end = end;
    return id;
  }
  int axis = 0;
  (cbox.max - cbox.min).maxCoeff(&axis);
  const int mid = (begin + end) / 2;
  std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                   [&](int a, int b) {
                     const double ca = centres[size_t(a)][axis], cb = centres[size_t(b)][axis];
                     return ca < cb || (ca == cb && a < b);
                   });
  const int left = build(begin, mid, centres);
  const int right = build(mid, end, centres);
  nodes_[size_t(id)].left = left;
  nodes_[size_t(id)].right = right;
  return id;
}

SurfacePoint ClosestPoint::closest(const Vec3& p) const {
  SurfacePoint best;
  double best_d2 = 1e300;
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[size_t(stack[--top])];
    if (box_distance2(node.box, p) > best_d2) continue;
    if (node.left < 0) {
      for (int k = node.begin; k < node.end; ++k) {
        const int t = order_[size_t(k)];
        Vec3 bary;
        const Vec3 q = closest_on_triangle(p, v_.row(f_(t, 0)), v_.row(f_(t, 1)), v_.row(f_(t, 2)), bary);
        const double d2 = (q - p).squaredNorm();
        if (d2 < best_d2 || (d2 == best_d2 && t < best.triangle)) {
          best_d2 = d2;
          best.triangle = t;
          best.point = q;
          best.bary = bary;
        }
      }
      continue;
    }
    // Nearer child last, so it is popped first.
    const Node& l = nodes_[size_t(node.left)];
    const Node& r = nodes_[size_t(node.right)];
    const bool left_first = box_distance2(l.box, p) <= box_distance2(r.box, p);
    stack[top++] = left_first ? node.right : node.left;
    stack[top++] = left_first ? node.left : node.right;
  }
  best.distance = std::sqrt(best_d2);
  return best;
}

SurfaceDistance distance_to_surface(const Positions& points, const ClosestPoint& surface) {
  SurfaceDistance d;
  for (long i = 0; i < points.rows(); ++i) {
    const double e = surface.closest(points.row(i)).distance;
    d.mean += e;
    d.max = std::max(d.max, e);
  }
  if (points.rows() > 0) d.mean /= double(points.rows());
  return d;
}

}  // namespace leman::mesh
