// The voxel work of a sculpt dab (brush formulas in brush.h, renormalisation in dab_kernels.h).
#include "implicit/dab_kernels.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

namespace leman::implicit {
namespace {

// Calls f(index, x, w) for the voxels x of lo .. hi strictly inside the brush (w = f(q) > 0).
template <class F>
void for_brush_voxels(const DabKernel& k, const Region& r, const Vec3i& lo, const Vec3i& hi,
                      F&& f) {
  const double R = k.radius, R2 = R * R;
  for (int i = lo.x(); i <= hi.x(); ++i) {
    const double di = i - k.centre.x();
    if (di * di >= R2) continue;
    for (int j = lo.y(); j <= hi.y(); ++j) {
      const double dj = j - k.centre.y(), dij = di * di + dj * dj;
      if (dij >= R2) continue;
      for (int l = lo.z(); l <= hi.z(); ++l) {
        const double dl = l - k.centre.z(), d2 = dij + dl * dl;
        if (d2 >= R2) continue;
        const double w = falloff(k.falloff, std::sqrt(d2) / R);
        if (w > 0) f(r.index(i, j, l), Vec3(i, j, l), w);
      }
    }
  }
}

// Central-difference slope (value per voxel) at voxel index `at` of r.
Vec3 central_slope(const Region& r, long at) {
  const float* c = r.v.data() + at;
  const long sx = r.stride_x(), sy = r.stride_y();
  return Vec3(0.5 * (double(c[sx]) - c[-sx]), 0.5 * (double(c[sy]) - c[-sy]),
              0.5 * (double(c[1]) - c[-1]));
}

// The value a voxel takes when its region of the brush writes `value`: values at or beyond the
// band's outside are the background.
float clamp_band(double value, float background) {
  return value >= background ? background : float(value);
}

// Whether a brushed value differs enough from the old one to count: a millionth of a voxel,
// far below any shape's detail, so that the rounding of a brush's arithmetic where its effect
// vanishes (its rim) never flags a voxel, and a voxel left alone keeps its value bit for bit.
bool moves(float value, float old, const DabKernel& k) {
  return std::abs(double(value) - old) > 1e-6 * k.dx;
}

bool displace(const DabKernel& k, const Region& phi, const Vec3i& lo, const Vec3i& hi, Region& out,
              std::vector<uint8_t>& changed) {
  Vec3 N, C;
  if (!area_plane(k, phi, lo, hi, N, C)) return false;
  const bool pinch = k.brush == Brush::pinch || k.brush == Brush::crease;
  const double along = k.brush == Brush::draw    ? k.amplitude
                       : k.brush == Brush::pinch ? 0.0
                                                 : -k.amplitude;
  // The surface point p moves to p + d(p); the new value at x is the old one at the point that
  // moves to x, found by fixed-point iteration p = x - d(p) (d varies slowly: |grad d| < 1/4).
  const auto d = [&](const Vec3& p) -> Vec3 {
    const double w = falloff(k.falloff, (p - k.centre).norm() / k.radius);
    if (w == 0) return Vec3::Zero();
    Vec3 v = (along * w) * N;
    if (pinch) {
      Vec3 t = k.centre - p;
      t -= t.dot(N) * N;  // towards the line through the centre along the area normal
      v += (k.fraction * w) * t;
    }
    return v;
  };
  bool any = false;
  for_brush_voxels(k, phi, lo, hi, [&](long at, const Vec3& x, double) {
    Vec3 p = x - d(x);
    p = x - d(p);
    p = x - d(p);
    const float v = clamp_band(phi.sample(p, nullptr), k.background);
    if (moves(v, phi.v[size_t(at)], k)) {
      out.v[size_t(at)] = v;
      changed[size_t(at)] = 1;
      any = true;
    }
  });
  return any;
}

bool inflate(const DabKernel& k, const Region& phi, const Vec3i& lo, const Vec3i& hi, Region& out,
             std::vector<uint8_t>& changed) {
  Vec3 N, C;
  if (!area_plane(k, phi, lo, hi, N, C)) return false;
  // Moving a distance field's surface by h along its normal lowers its values by h. Values at
  // the background carry no distance: the renormalisation extends the band to them.
  const double h = (k.brush == Brush::inflate ? 1 : -1) * k.amplitude * k.dx;
  bool any = false;
  for_brush_voxels(k, phi, lo, hi, [&](long at, const Vec3&, double w) {
    const float old = phi.v[size_t(at)];
    if (old >= k.background) return;
    const float v = clamp_band(old - h * w, k.background);
    if (moves(v, old, k)) {
      out.v[size_t(at)] = v;
      changed[size_t(at)] = 1;
      any = true;
    }
  });
  return any;
}

bool flatten(const DabKernel& k, const Region& phi, const Vec3i& lo, const Vec3i& hi, Region& out,
             std::vector<uint8_t>& changed) {
  Vec3 N, C;
  if (!area_plane(k, phi, lo, hi, N, C)) return false;
  // Blend towards the signed distance to the plane (C, N): the surface moves that fraction of
  // its way to the plane, from above and from below.
  bool any = false;
  for_brush_voxels(k, phi, lo, hi, [&](long at, const Vec3& x, double w) {
    const float old = phi.v[size_t(at)];
    if (old >= k.background) return;
    const double plane = (x - C).dot(N) * k.dx;
    const float v = clamp_band(old + k.fraction * w * (plane - old), k.background);
    if (moves(v, old, k)) {
      out.v[size_t(at)] = v;
      changed[size_t(at)] = 1;
      any = true;
    }
  });
  return any;
}

bool smooth(const DabKernel& k, const Region& phi, const Vec3i& lo, const Vec3i& hi, Region& out,
            std::vector<uint8_t>& changed) {
  // Volume-preserving mean-curvature flow: the Laplacian of a signed distance is its mean
  // curvature (the sum of the principal ones), here as (mean of the six neighbours - value),
  // i.e. kappa dx^2 / 6. Less its mean over the surface under the brush (weighted as the
  // motion is), the surface moves where it is more or less curved than its surroundings and
  // the volume stays (a sphere does not shrink).
  Region cur = phi, next;
  const long sx = phi.stride_x(), sy = phi.stride_y();
  const double near = k.band * k.dx;
  std::vector<std::pair<long, double>> voxels;  // (index, falloff) of the voxels it moves
  for_brush_voxels(k, phi, lo, hi, [&](long at, const Vec3&, double w) {
    if (std::abs(phi.v[size_t(at)]) < near) voxels.emplace_back(at, w);
  });
  bool any = false;
  for (int it = 0; it < kSmoothIterations; ++it) {
    double sum = 0, weight = 0;
    std::vector<double> lap(voxels.size());
    for (size_t n = 0; n < voxels.size(); ++n) {
      const float* c = cur.v.data() + voxels[n].first;
      lap[n] = (double(c[sx]) + c[-sx] + c[sy] + c[-sy] + c[1] + c[-1]) / 6 - c[0];
      const double o = voxels[n].second * std::max(0.0, 1 - std::abs(c[0]) / k.dx);
      sum += o * lap[n];
      weight += o;
    }
    if (weight == 0) return any;  // no surface under the brush
    const double mean = sum / weight;
    next = cur;
    for (size_t n = 0; n < voxels.size(); ++n) {
      const long at = voxels[n].first;
      next.v[size_t(at)] = clamp_band(
          cur.v[size_t(at)] + k.fraction * voxels[n].second * (lap[n] - mean), k.background);
    }
    std::swap(cur, next);
  }
  for (const auto& [at, w] : voxels)
    if (moves(cur.v[size_t(at)], phi.v[size_t(at)], k)) {
      out.v[size_t(at)] = cur.v[size_t(at)];
      changed[size_t(at)] = 1;
      any = true;
    }
  return any;
}

bool grab(const DabKernel& k, const Region& phi, const Region& base, const Vec3i& lo,
          const Vec3i& hi, Region& out, std::vector<uint8_t>& changed) {
  // The stroke's starting field carried along: the point p0 goes to p0 + w0(p0) D, so the value
  // at x is the starting one at p0 = x - t D with t = w0(x - t D). Where the map folds (D more
  // than the falloff's slope allows) several t solve it: the largest, the moved surface, wins,
  // as the grabbed part of a mesh would pass over what it meets.
  const double R = k.radius;
  const Vec3 D = k.grab_by;
  const double D2 = D.squaredNorm();
  const auto g = [&](const Vec3& x, double t) {
    return t - falloff(k.falloff, (x - t * D - k.grab_from).norm() / R);
  };
  bool any = false;
  for (int i = lo.x(); i <= hi.x(); ++i)
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int l = lo.z(); l <= hi.z(); ++l) {
        const Vec3 x(i, j, l);
        const long at = phi.index(i, j, l);
        float v = base.v[size_t(at)];
        // Unmoved unless the segment from x - D to x passes within R of the start.
        const double s = D2 > 0 ? std::clamp((k.grab_from - (x - D)).dot(D) / D2, 0.0, 1.0) : 1.0;
        if ((x - D + s * D - k.grab_from).norm() < R) {
          // g(1) >= 0; scan down to the first t with g(t) <= 0, then bisect.
          constexpr int kScan = 8, kBisect = 18;
          double t_hi = 1, t_lo = -1;
          for (int n = kScan - 1; n >= 0; --n) {
            const double t = double(n) / kScan;
            if (g(x, t) <= 0) {
              t_lo = t;
              break;
            }
            t_hi = t;
          }
          if (t_lo >= 0) {
            for (int n = 0; n < kBisect; ++n) {
              const double t = 0.5 * (t_lo + t_hi);
              (g(x, t) <= 0 ? t_lo : t_hi) = t;
            }
            const double t = g(x, t_lo) == 0 ? t_lo : 0.5 * (t_lo + t_hi);
            if (t > 0) v = clamp_band(base.sample(x - t * D, nullptr), k.background);
          }
        }
        if (moves(v, phi.v[size_t(at)], k)) {
          out.v[size_t(at)] = v;
          changed[size_t(at)] = 1;
          any = true;
        }
      }
  return any;
}

bool sphere(const DabKernel& k, const Region& phi, const Region& base, Region& spheres,
            const Vec3i& lo, const Vec3i& hi, Region& out, std::vector<uint8_t>& changed) {
  // The stroke's spheres united (an exact distance outside them), then blended with the
  // starting field by a smooth minimum (add) or maximum (subtract) of width `blend`.
  const bool add = k.brush == Brush::add;
  const double blend = k.blend * k.dx;
  bool any = false;
  for (int i = lo.x(); i <= hi.x(); ++i)
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int l = lo.z(); l <= hi.z(); ++l) {
        const double s = ((Vec3(i, j, l) - k.centre).norm() - k.sphere_radius) * k.dx;
        float& united = spheres.at(i, j, l);
        if (!(s < united)) continue;
        united = float(s);
        const double b = base.at(i, j, l);
        const double v =
            add ? smooth_min(b, united, blend) : -smooth_min(-b, united, blend);  // max(b, -united)
        const long at = phi.index(i, j, l);
        const float f = clamp_band(v, k.background);
        if (moves(f, phi.v[size_t(at)], k)) {
          out.v[size_t(at)] = f;
          changed[size_t(at)] = 1;
          any = true;
        }
      }
  return any;
}

}  // namespace

void Region::reset(const Vec3i& l, const Vec3i& h) {
  lo = l;
  hi = h;
  const Vec3i d = (h - l + Vec3i::Ones()).cwiseMax(0);
  ny_ = d.y();
  nz_ = d.z();
  v.resize(size_t(long(d.x()) * d.y() * d.z()));
}

float Region::sample(const Vec3& p, Vec3* slope) const {
  // trilinear_at()'s interpolant, on this box's layout.
  int c[3];
  float f[3];
  for (int a = 0; a < 3; ++a) {
    const double x = std::clamp(p[a], double(lo[a]), double(hi[a]));
    c[a] = std::min(int(std::floor(x)), hi[a] - 1);
    f[a] = float(x - c[a]);
  }
  const float* s = v.data() + index(c[0], c[1], c[2]);
  const long sx = ny_ * nz_, sy = nz_;
  const float s0 = s[0], s1 = s[sx], s2 = s[sy], s3 = s[sx + sy];
  const float s4 = s[1], s5 = s[sx + 1], s6 = s[sy + 1], s7 = s[sx + sy + 1];
  const float u = f[0], w_ = f[1], t = f[2];
  const float a00 = s0 + u * (s1 - s0), a10 = s2 + u * (s3 - s2);
  const float a01 = s4 + u * (s5 - s4), a11 = s6 + u * (s7 - s6);
  const float b0 = a00 + w_ * (a10 - a00), b1 = a01 + w_ * (a11 - a01);
  if (slope) {
    const float d00 = s1 - s0, d10 = s3 - s2, d01 = s5 - s4, d11 = s7 - s6;
    const float e0 = d00 + w_ * (d10 - d00), e1 = d01 + w_ * (d11 - d01);
    *slope = Vec3(e0 + t * (e1 - e0), (a10 - a00) + t * ((a11 - a01) - (a10 - a00)), b1 - b0);
  }
  return b0 + t * (b1 - b0);
}

float Region::sample_smooth(const Vec3& p, Vec3& gradient) const {
  int c[3];
  float f[3];
  for (int a = 0; a < 3; ++a) {
    const double x = std::clamp(p[a], double(lo[a] + 1), double(hi[a] - 1));
    c[a] = std::min(int(std::floor(x)), hi[a] - 2);
    f[a] = float(x - c[a]);
  }
  const long sx = ny_ * nz_, sy = nz_;
  const long step[3] = {sx, sy, 1};
  gradient.setZero();
  double value = 0;
  for (int n = 0; n < 8; ++n) {
    const int dx = n & 1, dy = (n >> 1) & 1, dz = (n >> 2) & 1;
    const double w = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
    const float* s = v.data() + index(c[0] + dx, c[1] + dy, c[2] + dz);
    value += w * s[0];
    for (int a = 0; a < 3; ++a) gradient[a] += w * 0.5 * (double(s[step[a]]) - s[-step[a]]);
  }
  return float(value);
}

double smooth_min(double a, double b, double k) {
  if (!(k > 0)) return std::min(a, b);
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

bool area_plane(const DabKernel& k, const Region& phi, const Vec3i& lo, const Vec3i& hi,
                Vec3& normal, Vec3& centre) {
  Vec3 n_sum = Vec3::Zero(), c_sum = Vec3::Zero();
  double weight = 0;
  const float near = float(k.dx);
  for_brush_voxels(k, phi, lo, hi, [&](long at, const Vec3& x, double w) {
    const float v = phi.v[size_t(at)];
    if (!(std::abs(v) < near)) return;
    const Vec3 g = central_slope(phi, at);
    const double gn = g.norm();
    if (gn <= 0) return;
    const Vec3 n = g / gn;
    const double o = w * (1 - std::abs(v) / k.dx);
    n_sum += o * n;
    c_sum += o * (x - (v / k.dx) * n);
    weight += o;
  });
  if (!(weight > 0) || n_sum.norm() == 0) return false;
  normal = n_sum.normalized();
  centre = c_sum / weight;
  return true;
}

bool apply_dab(const DabKernel& k, const Region& phi, const Region* base, Region* spheres,
               const Vec3i& lo, const Vec3i& hi, Region& out, std::vector<uint8_t>& changed) {
  out = phi;
  changed.assign(phi.v.size(), 0);
  switch (k.brush) {
    case Brush::draw:
    case Brush::carve:
    case Brush::pinch:
    case Brush::crease:
      return displace(k, phi, lo, hi, out, changed);
    case Brush::inflate:
    case Brush::deflate:
      return inflate(k, phi, lo, hi, out, changed);
    case Brush::flatten:
      return flatten(k, phi, lo, hi, out, changed);
    case Brush::smooth:
      return smooth(k, phi, lo, hi, out, changed);
    case Brush::grab:
      return base && grab(k, phi, *base, lo, hi, out, changed);
    case Brush::add:
    case Brush::subtract:
      return base && spheres && sphere(k, phi, *base, *spheres, lo, hi, out, changed);
  }
  return false;
}

void dilate(const Region& shape, std::vector<uint8_t>& mask, int by, const Vec3i& lo,
            const Vec3i& hi) {
  // Separable: the union over a (2 by + 1)^3 cube is three passes of 2 by + 1 along one axis.
  std::vector<uint8_t> tmp(mask.size());
  const long stride[3] = {shape.stride_x(), shape.stride_y(), 1};
  for (int a = 0; a < 3; ++a) {
    std::fill(tmp.begin(), tmp.end(), 0);
    for (int i = lo.x(); i <= hi.x(); ++i)
      for (int j = lo.y(); j <= hi.y(); ++j)
        for (int l = lo.z(); l <= hi.z(); ++l) {
          const int c[3] = {i, j, l};
          const long at = shape.index(i, j, l);
          uint8_t m = 0;
          for (int o = -by; o <= by && !m; ++o) {
            const int q = c[a] + o;
            if (q < lo[a] || q > hi[a]) continue;
            m = mask[size_t(at + o * stride[a])];
          }
          tmp[size_t(at)] = m;
        }
    mask.swap(tmp);
  }
}

bool project_to_surface(const Region& phi, Vec3& p, double reach, double dx) {
  const Vec3 start = p;
  const Vec3 lo = (phi.lo + Vec3i::Ones()).cast<double>(),
             hi = (phi.hi - Vec3i::Constant(2)).cast<double>();
  // Newton's steps along the gradient (voxels) until the value is a ten-thousandth of a voxel,
  // then one more: convergence is quadratic there, so where the iteration stops no longer
  // depends on rounding (mirrored starts end at mirrored points).
  bool close = false;
  for (int it = 0; it < 10; ++it) {
    Vec3 g;
    const double v = phi.sample_smooth(p, g);
    const double g2 = g.squaredNorm();
    if (!(g2 > 1e-6 * dx * dx)) return false;
    p -= (v / g2) * g;
    if ((p.array() < lo.array()).any() || (p.array() > hi.array()).any()) return false;
    if ((p - start).norm() > reach) return false;
    if (close) return true;
    close = std::abs(v) < 1e-4 * dx;
  }
  return false;
}

namespace {

// One Godunov update of the eikonal equation |grad u| = 1 on a voxel grid of spacing h, from
// the smallest known neighbour value along each axis (infinity where none): the largest u
// with sum over axes of max(u - a, 0)^2 = h^2 (Zhao's fast sweeping / Sethian's fast marching).
double eikonal(double a0, double a1, double a2, double h) {
  double a[3] = {a0, a1, a2};
  std::sort(a, a + 3);
  double u = a[0] + h;
  if (u <= a[1]) return u;
  const double s2 = a[0] + a[1], d = a[0] - a[1];
  u = 0.5 * (s2 + std::sqrt(std::max(0.0, 2 * h * h - d * d)));
  if (u <= a[2]) return u;
  const double s3 = s2 + a[2], q = a[0] * a[0] + a[1] * a[1] + a[2] * a[2] - h * h;
  return (s3 + std::sqrt(std::max(0.0, s3 * s3 - 3 * q))) / 3;
}

}  // namespace

void renormalise(const DabKernel& k, const Region& out, const std::vector<uint8_t>& mask,
                 const Vec3i& lo, const Vec3i& hi, Region& result, RenormaliseScratch& scratch) {
  result = out;
  const long sx = out.stride_x(), sy = out.stride_y();
  const float bg = k.background;
  // 0: to compute; 1: known (outside the mask, or next to the surface); 2: computed by marching.
  std::vector<uint8_t>& state = scratch.state;
  state.assign(out.v.size(), 1);
  std::vector<long>& todo = scratch.todo;
  todo.clear();
  for (int i = lo.x(); i <= hi.x(); ++i)
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int l = lo.z(); l <= hi.z(); ++l) {
        const long at = out.index(i, j, l);
        if (!mask[size_t(at)]) continue;
        const float* c = out.v.data() + at;
        const float v = c[0];
        const bool inside = v < 0;
        bool interface = false;
        for (int a = -1; a <= 1 && !interface; ++a)
          for (int b = -1; b <= 1 && !interface; ++b)
            for (int e = -1; e <= 1 && !interface; ++e)
              interface = (c[a * sx + b * sy + e] < 0) != inside;
        if (interface) {
          // Russo & Smereka's sub-cell fix: value over gradient length, the larger of the
          // central differences' and of any one-sided difference (kinks), in m per m.
          const double central = central_slope(out, at).norm();
          double one_sided = 0;
          for (long st : {sx, sy, 1L})
            one_sided =
                std::max({one_sided, std::abs(double(c[st]) - v), std::abs(double(c[-st]) - v)});
          const double g = std::max(central, one_sided) / k.dx;
          if (g > 1e-6) result.v[size_t(at)] = clamp_band(v / g, bg);
          continue;
        }
        // Within two voxels of the surface the gradient reads no clamped value: the distance to
        // the surface found along it is accurate to a small fraction of a voxel.
        Vec3 p(i, j, l);
        if (std::abs(v) < 2 * k.dx && project_to_surface(out, p, 3, k.dx)) {
          const double d = (p - Vec3(i, j, l)).norm() * k.dx;
          result.v[size_t(at)] = clamp_band(inside ? -d : d, bg);
          continue;
        }
        state[size_t(at)] = 0;
        todo.push_back(at);
      }
  // The rest by fast marching outwards from what is known (each side of the surface on its own),
  // in order of distance: an eikonal solution consistent with the voxels around the mask. Ties
  // go by index, so the order, and the result, is deterministic.
  const long step[3] = {sx, sy, 1};
  const auto tentative = [&](long at, bool inside) {
    double a[3];
    for (int ax = 0; ax < 3; ++ax) {
      a[ax] = std::numeric_limits<double>::infinity();
      for (long n : {at - step[ax], at + step[ax]}) {
        if (state[size_t(n)] == 0) continue;
        const float u = result.v[size_t(n)];
        if ((u < 0) != inside) continue;
        a[ax] = std::min(a[ax], std::abs(double(u)));
      }
    }
    return eikonal(a[0], a[1], a[2], k.dx);
  };
  // Marching stops at the band's width on either side: beyond it the exterior is the
  // background and the interior keeps the brush's values (negative, as deep as they were).
  using Item = std::pair<double, long>;
  std::vector<Item>& heap = scratch.heap;  // a binary min-heap (std::push_heap with greater)
  heap.clear();
  std::vector<double>& best = scratch.best;
  best.assign(out.v.size(), std::numeric_limits<double>::infinity());
  const auto offer = [&](long at, double t) {
    if (!(t < best[size_t(at)])) return;
    best[size_t(at)] = t;
    if (t < bg) {
      heap.emplace_back(t, at);
      std::push_heap(heap.begin(), heap.end(), std::greater<Item>());
    }
  };
  for (long at : todo) offer(at, tentative(at, out.v[size_t(at)] < 0));
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), std::greater<Item>());
    const auto [u, at] = heap.back();
    heap.pop_back();
    if (state[size_t(at)] != 0 || u != best[size_t(at)]) continue;
    const bool inside = out.v[size_t(at)] < 0;
    state[size_t(at)] = 2;
    result.v[size_t(at)] = clamp_band(inside ? -u : u, bg);
    for (int ax = 0; ax < 3; ++ax)
      for (long n : {at - step[ax], at + step[ax]})
        if (state[size_t(n)] == 0 && (out.v[size_t(n)] < 0) == inside)
          offer(n, tentative(n, inside));
  }
  // What the march reached but did not settle lies at least the band's width from the surface
  // (every voxel nearer was settled first): the exterior ones are the background, the interior
  // ones at least that deep.
  for (long at : todo) {
    if (state[size_t(at)] != 0 || best[size_t(at)] == std::numeric_limits<double>::infinity())
      continue;
    const float v = out.v[size_t(at)];
    result.v[size_t(at)] = v >= 0 ? bg : std::min(v, -bg);
  }
  // What no known voxel reached (cut off by the mask's edge) keeps the brush's value.
}

}  // namespace leman::implicit
