#include "document/skin_checks.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "mesh/self_intersections.h"
#include "rig/animation.h"

namespace leman::model {
namespace {

// The trilinear interpolant of a sampled distance changes slightly faster than the distance
// itself: a margin on the corner bound.
constexpr double kLipschitz = 1.25;

struct Deepest {
  double free = 0, pinned = 0;
  int triangle = -1, muscle = -1;
};

Deepest join(Deepest a, const Deepest& b) {
  if (b.free > a.free || (b.free == a.free && b.triangle >= 0 && (a.triangle < 0 || b.triangle < a.triangle))) {
    a.free = b.free;
    a.triangle = b.triangle;
    a.muscle = b.muscle;
  }
  a.pinned = std::max(a.pinned, b.pinned);
  return a;
}

}  // namespace

FrameCheck check_frame(const Positions& x, const Triangles& tri, const VecXi* pin_link,
                       const implicit::UnionQuery& muscles, const SurfaceCheckOptions& opt) {
  FrameCheck out;
  out.self_intersections = int(mesh::find_self_intersections(x, tri).count());
  if (muscles.size() == 0) return out;
  double spacing = opt.spacing;
  if (!(spacing > 0)) {
    double voxel = 0;
    for (size_t m = 0; m < muscles.size(); ++m) voxel = std::max(voxel, muscles.placed(m).level_set.voxel_size());
    spacing = 0.5 * voxel;
  }
  VecX d;
  Positions g;
  VecXi which;
  muscles.query(x, d, g, which);
  auto pinned = [&](int v) { return pin_link && (*pin_link)[v] >= 0; };
  const Deepest deepest = tbb::parallel_reduce(
      tbb::blocked_range<long>(0, tri.rows(), 256), Deepest(),
      [&](const tbb::blocked_range<long>& br, Deepest acc) {
        Positions samples;
        VecX sd;
        Positions sg;
        VecXi sw;
        for (long t = br.begin(); t < br.end(); ++t) {
          const int a = tri(t, 0), b = tri(t, 1), c = tri(t, 2);
          const Vec3 pa = x.row(a), pb = x.row(b), pc = x.row(c);
          const double longest = std::max({(pa - pb).norm(), (pb - pc).norm(), (pc - pa).norm()});
          // Every point of the triangle is within `longest` of each corner: if one corner is
          // farther than that from every muscle, the whole triangle is outside.
          if (std::max({d[a], d[b], d[c]}) > kLipschitz * longest) continue;
          const int n = std::max(1, int(std::ceil(longest / spacing)));
          samples.resize((n + 1) * (n + 2) / 2, 3);
          long k = 0;
          for (int i = 0; i <= n; ++i)
            for (int j = 0; i + j <= n; ++j) {
              const double u = double(i) / n, v = double(j) / n;
              samples.row(k++) = ((1 - u - v) * pa + u * pb + v * pc).transpose();
            }
          muscles.query(samples, sd, sg, sw);
          long worst = 0;
          for (long s = 1; s < k; ++s)
            if (sd[s] < sd[worst]) worst = s;
          const double depth = -sd[worst];
          if (depth <= 0 || sw[worst] < 0) continue;
          if (pinned(a) && pinned(b) && pinned(c)) {
            acc.pinned = std::max(acc.pinned, depth);
          } else if (depth > acc.free) {
            acc.free = depth;
            acc.triangle = int(t);
            acc.muscle = sw[worst];
          }
        }
        return acc;
      },
      join);
  out.surface_penetration = deepest.free;
  out.pinned_surface_penetration = deepest.pinned;
  out.deepest_triangle = deepest.triangle;
  out.deepest_muscle = deepest.muscle;
  return out;
}

double largest_stretch(const Positions& x, const Positions& rest, const Triangles& tri, const VecXi* pin_link) {
  check(x.rows() == rest.rows(), "check: the skin has " + std::to_string(x.rows()) + " vertices, its rest " +
                                     std::to_string(rest.rows()));
  double worst = 0;
  for (long t = 0; t < tri.rows(); ++t) {
    const int a = tri(t, 0), b = tri(t, 1), c = tri(t, 2);
    if (pin_link && (*pin_link)[a] >= 0 && (*pin_link)[b] >= 0 && (*pin_link)[c] >= 0) continue;
    const double r = (rest.row(b) - rest.row(a)).cross(rest.row(c) - rest.row(a)).norm();
    if (!(r > 0)) continue;
    worst = std::max(worst, (x.row(b) - x.row(a)).cross(x.row(c) - x.row(a)).norm() / r);
  }
  return worst;
}

bool same_posture(const Scene& scene, double a, double b) {
  const Pose pa = evaluate(scene.skeleton, scene.animation, a, &scene.pose);
  const Pose pb = evaluate(scene.skeleton, scene.animation, b, &scene.pose);
  return pa.dofs == pb.dofs && pa.root == pb.root && scene.activations_at(a) == scene.activations_at(b);
}

double largest_motion(const Positions& a, const Positions& b) {
  if (a.rows() != b.rows() || a.rows() == 0) return 0;
  return std::sqrt((a - b).rowwise().squaredNorm().maxCoeff());
}

}  // namespace leman::model
