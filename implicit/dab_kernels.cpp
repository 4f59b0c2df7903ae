// The voxel work of a sculpt dab (brush formulas in brush.h, renormalisation in dab_kernels.h).
#include "implicit/dab_kernels.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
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

// Calls f(i) for every i of lo .. hi, slabs of x on TBB's threads. For work whose voxels are
// independent: the result does not depend on the threads.
template <class F>
void parallel_x(int lo, int hi, F&& f) {
  tbb::parallel_for(tbb::blocked_range<int>(lo, hi + 1, 2), [&](const tbb::blocked_range<int>& r) {
    for (int i = r.begin(); i < r.end(); ++i) f(i);
  });
}

// for_brush_voxels() for a brush whose voxels are independent, on TBB's threads.
template <class F>
void for_brush_voxels_parallel(const DabKernel& k, const Region& r, const Vec3i& lo,
                               const Vec3i& hi, F&& f) {
  const double R = k.radius, R2 = R * R;
  parallel_x(lo.x(), hi.x(), [&](int i) {
    const double di = i - k.centre.x();
    if (di * di >= R2) return;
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
  });
}

// Writes a brushed value where it moves: the kernels' common last step.
struct Writer {
  const DabKernel& k;
  const Region& phi;
  Region& out;
  std::vector<uint8_t>& changed;
  std::atomic<bool> any{false};
  void operator()(long at, float v) {
    if (!moves(v, phi.v[size_t(at)])) return;
    out.v[size_t(at)] = v;
    changed[size_t(at)] = 1;
    any.store(true, std::memory_order_relaxed);
  }
  // Whether a brushed value differs enough from the old one to count: a millionth of a voxel,
  // far below any shape's detail, so that the rounding of a brush's arithmetic where its effect
  // vanishes (its rim) never flags a voxel, and a voxel left alone keeps its value bit for bit.
  bool moves(float value, float old) const { return std::abs(double(value) - old) > 1e-6 * k.dx; }
};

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
  Writer write{k, phi, out, changed};
  for_brush_voxels_parallel(k, phi, lo, hi, [&](long at, const Vec3& x, double) {
    Vec3 p = x - d(x);
    p = x - d(p);
    p = x - d(p);
    write(at, clamp_band(phi.sample(p, nullptr), k.background));
  });
  return write.any;
}

bool inflate(const DabKernel& k, const Region& phi, const Vec3i& lo, const Vec3i& hi, Region& out,
             std::vector<uint8_t>& changed) {
  Vec3 N, C;
  if (!area_plane(k, phi, lo, hi, N, C)) return false;
  // Moving a distance field's surface by h along its normal lowers its values by h. Values at
  // the background carry no distance: the renormalisation extends the band to them.
  const double h = (k.brush == Brush::inflate ? 1 : -1) * k.amplitude * k.dx;
  Writer write{k, phi, out, changed};
  for_brush_voxels_parallel(k, phi, lo, hi, [&](long at, const Vec3&, double w) {
    const float old = phi.v[size_t(at)];
    if (old < k.background) write(at, clamp_band(old - h * w, k.background));
  });
  return write.any;
}

bool flatten(const DabKernel& k, const Region& phi, const Vec3i& lo, const Vec3i& hi, Region& out,
             std::vector<uint8_t>& changed) {
  Vec3 N, C;
  if (!area_plane(k, phi, lo, hi, N, C)) return false;
  // Blend towards the signed distance to the plane (C, N): the surface moves that fraction of
  // its way to the plane, from above and from below.
  Writer write{k, phi, out, changed};
  for_brush_voxels_parallel(k, phi, lo, hi, [&](long at, const Vec3& x, double w) {
    const float old = phi.v[size_t(at)];
    if (old >= k.background) return;
    const double plane = (x - C).dot(N) * k.dx;
    write(at, clamp_band(old + k.fraction * w * (plane - old), k.background));
  });
  return write.any;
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
    if (weight == 0) return false;  // no surface under the brush
    const double mean = sum / weight;
    next = cur;
    for (size_t n = 0; n < voxels.size(); ++n) {
      const long at = voxels[n].first;
      next.v[size_t(at)] = clamp_band(
          cur.v[size_t(at)] + k.fraction * voxels[n].second * (lap[n] - mean), k.background);
    }
    std::swap(cur, next);
  }
  Writer write{k, phi, out, changed};
  for (const auto& [at, w] : voxels) write(at, cur.v[size_t(at)]);
  return write.any;
}

// The stroke's starting field carried along by the grab's displacement, at voxel x.
float carried(const DabKernel& k, const Region& base, const Vec3& x, long at) {
  // The point p0 goes to p0 + w0(p0) D, so the value at x is the starting one at p0 = x - t D
  // with t = w0(x - t D), a root of g(t) = t - w0(x - t D) on [0, 1] (g(0) <= 0 <= g(1)).
  // Where the map folds (D more than the falloff's slope allows) several t solve it: the
  // largest, the moved surface, wins, as the grabbed part of a mesh would pass over what it
  // meets.
  const double R = k.radius;
  const Vec3 D = k.grab_by;
  const double D2 = D.squaredNorm();
  const float v = base.v[size_t(at)];
  if (D2 == 0) return v;  // nothing moved: the starting field
  // Unmoved unless the segment from x - D to x passes within R of the start.
  const double s = std::clamp((k.grab_from - (x - D)).dot(D) / D2, 0.0, 1.0);
  if (!((x - D + s * D - k.grab_from).norm() < R)) return v;
  const auto g = [&](double t) {
    return t - falloff(k.falloff, (x - t * D - k.grab_from).norm() / R);
  };
  // Scan down from g(1) >= 0 to the first t with g(t) <= 0, then regula falsi (the Illinois
  // variant) inside that bracket.
  constexpr int kScan = 4;
  double a = 0, b = 1, ga = g(0), gb = g(1);
  for (int n = kScan - 1; n >= 0; --n) {
    const double t = double(n) / kScan, gt = n == 0 ? ga : g(t);
    if (gt <= 0) {
      a = t;
      ga = gt;
      break;
    }
    b = t;
    gb = gt;
  }
  double t = a;
  if (ga < 0) {
    int side = 0;
    for (int n = 0; n < 30 && b - a > 1e-9; ++n) {
      t = (a * gb - b * ga) / (gb - ga);
      const double gt = g(t);
      if (gt <= 0) {
        a = t;
        ga = gt;
        if (side == -1) gb *= 0.5;
        side = -1;
      } else {
        b = t;
        gb = gt;
        if (side == 1) ga *= 0.5;
        side = 1;
      }
      if (std::abs(gt) < 1e-9) break;
    }
  }
  return t > 0 ? clamp_band(base.sample(x - t * D, nullptr), k.background) : v;
}

bool grab(const DabKernel& k, const Region& phi, const Region& base, GrabTrace& trace,
          const Vec3i& lo, const Vec3i& hi, Region& out, std::vector<uint8_t>& changed) {
  // The carried field over the box, written where it differs from the previous dab's: what this
  // dab moves, and what the previous one moved and this one puts back.
  Region& next = trace.next;
  const Region& last = trace.last;
  next.reset(lo, hi);
  Writer write{k, phi, out, changed};
  parallel_x(lo.x(), hi.x(), [&](int i) {
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int l = lo.z(); l <= hi.z(); ++l) {
        const long at = phi.index(i, j, l);
        const float v = carried(k, base, Vec3(i, j, l), at);
        next.at(i, j, l) = v;
        const float before = last.contains(i, j, l) ? last.at(i, j, l) : base.v[size_t(at)];
        if (write.moves(v, before)) write(at, v);
      }
  });
  std::swap(trace.last, trace.next);
  return write.any;
}

bool sphere(const DabKernel& k, const Region& phi, const Region& base, Region& spheres,
            const Vec3i& lo, const Vec3i& hi, Region& out, std::vector<uint8_t>& changed) {
  // The stroke's spheres united (an exact distance outside them), then blended with the
  // starting field by a smooth minimum (add) or maximum (subtract) of width `blend`.
  const bool add = k.brush == Brush::add;
  const double blend = k.blend * k.dx;
  // Beyond the band and the blend from the sphere it changes nothing (a value at the
  // background blends with the base's, which is at most the background).
  const double reach = double(k.background) + blend;
  Writer write{k, phi, out, changed};
  parallel_x(lo.x(), hi.x(), [&](int i) {
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int l = lo.z(); l <= hi.z(); ++l) {
        const double s = ((Vec3(i, j, l) - k.centre).norm() - k.sphere_radius) * k.dx;
        if (s > reach) continue;
        float& united = spheres.at(i, j, l);
        if (!(s < united)) continue;
        united = float(s);
        const double b = base.at(i, j, l);
        const double v =
            add ? smooth_min(b, united, blend) : -smooth_min(-b, united, blend);  // max(b, -united)
        write(phi.index(i, j, l), clamp_band(v, k.background));
      }
  });
  return write.any;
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
  const long step[3] = {ny_ * nz_, nz_, 1};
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
               GrabTrace* trace, const Vec3i& lo, const Vec3i& hi, Region& out,
               std::vector<uint8_t>& changed) {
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
      return base && trace && grab(k, phi, *base, *trace, lo, hi, out, changed);
    case Brush::add:
    case Brush::subtract:
      return base && spheres && sphere(k, phi, *base, *spheres, lo, hi, out, changed);
  }
  return false;
}

void dilate(const Region& shape, std::vector<uint8_t>& mask, int by, const Vec3i& lo,
            const Vec3i& hi) {
  // Separable: the union over a (2 by + 1)^3 cube is three passes along one axis each, every
  // line scanned forwards and backwards for the distance to its nearest flag.
  std::vector<uint8_t> tmp(mask);
  const long stride[3] = {shape.stride_x(), shape.stride_y(), 1};
  for (int a = 0; a < 3; ++a) {
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    const int n = hi[a] - lo[a] + 1;
    for (int u = lo[b]; u <= hi[b]; ++u)
      for (int w = lo[c]; w <= hi[c]; ++w) {
        Vec3i at0;
        at0[a] = lo[a];
        at0[b] = u;
        at0[c] = w;
        const long first = shape.index(at0.x(), at0.y(), at0.z());
        int since = by + 1;
        for (int i = 0; i < n; ++i) {
          const long at = first + i * stride[a];
          since = mask[size_t(at)] ? 0 : since + 1;
          tmp[size_t(at)] = since <= by;
        }
        since = by + 1;
        for (int i = n - 1; i >= 0; --i) {
          const long at = first + i * stride[a];
          since = mask[size_t(at)] ? 0 : since + 1;
          tmp[size_t(at)] |= since <= by;
        }
      }
    for (int u = lo[b]; u <= hi[b]; ++u)
      for (int w = lo[c]; w <= hi[c]; ++w) {
        Vec3i at0;
        at0[a] = lo[a];
        at0[b] = u;
        at0[c] = w;
        const long first = shape.index(at0.x(), at0.y(), at0.z());
        for (int i = 0; i < n; ++i)
          mask[size_t(first + i * stride[a])] = tmp[size_t(first + i * stride[a])];
      }
  }
}

bool project_to_surface(const Region& phi, Vec3& p, double reach, double dx) {
  const Vec3 start = p;
  const Vec3 lo = (phi.lo + Vec3i::Ones()).cast<double>(),
             hi = (phi.hi - Vec3i::Constant(2)).cast<double>();
  // Newton's steps along the gradient (voxels) until the value is a thousandth of a voxel,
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
    close = std::abs(v) < 1e-3 * dx;
  }
  return false;
}

namespace {

// One Godunov update of the eikonal equation |grad u| = 1 on a voxel grid of spacing h, from
// the smallest known neighbour value along each axis (infinity where none): the largest u
// with sum over axes of max(u - a, 0)^2 = h^2 (Zhao's fast sweeping / Sethian's fast marching).
double eikonal(double a0, double a1, double a2, double h) {
  double a[3] = {a0, a1, a2};
  if (a[0] > a[1]) std::swap(a[0], a[1]);
  if (a[1] > a[2]) std::swap(a[1], a[2]);
  if (a[0] > a[1]) std::swap(a[0], a[1]);
  double u = a[0] + h;
  if (u <= a[1]) return u;
  const double s2 = a[0] + a[1], d = a[0] - a[1];
  u = 0.5 * (s2 + std::sqrt(std::max(0.0, 2 * h * h - d * d)));
  if (u <= a[2]) return u;
  const double s3 = s2 + a[2], q = a[0] * a[0] + a[1] * a[1] + a[2] * a[2] - h * h;
  return (s3 + std::sqrt(std::max(0.0, s3 * s3 - 3 * q))) / 3;
}

// The renormalisation rescales a voxel next to the surface only when its gradient's length
// (m per m) is below this or above its inverse (see renormalise()).
constexpr double kStretched = 2.0 / 3;

}  // namespace

void renormalise(const DabKernel& k, const Region& out, const std::vector<uint8_t>& mask,
                 const Vec3i& lo, const Vec3i& hi, Region& result, RenormaliseScratch& scratch) {
  result = out;
  const long sx = out.stride_x(), sy = out.stride_y();
  const float bg = k.background;
  // 0: to compute, not reached yet; 1: known (outside the mask, or next to the surface);
  // 2: to compute, reached (its value may still improve).
  std::vector<uint8_t>& state = scratch.state;
  state.assign(out.v.size(), 1);
  // The voxels next to the surface, slab by slab on TBB's threads (each on its own); the others
  // listed per slab, so the list's order is the voxels' order whatever the threads.
  const int slabs = hi.x() - lo.x() + 1;
  if (int(scratch.slab_todo.size()) < slabs) scratch.slab_todo.resize(size_t(slabs));
  parallel_x(lo.x(), hi.x(), [&](int i) {
    std::vector<long>& slab = scratch.slab_todo[size_t(i - lo.x())];
    slab.clear();
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int l = lo.z(); l <= hi.z(); ++l) {
        const long at = out.index(i, j, l);
        if (!mask[size_t(at)]) continue;
        const float* c = out.v.data() + at;
        const float v = c[0];
        const bool inside = v < 0;
        // Next to the surface (a sign change along an axis): the distance from the zero
        // level's crossings of the voxel's edges, as a plane through them gives it,
        // d = 1 / sqrt(sum over axes of 1 / t^2), t the nearest crossing along the axis (voxels,
        // linear along the edge, as the trilinear interpolant and the mesher place it). It is
        // the sub-cell fix of Russo & Smereka 2000 without the gradient: a crossing moves only
        // by the curvature within a voxel, whatever the brush did to the slopes on either side
        // (a gradient's length, or a one-sided slope across the surface, would pull the value
        // of the shallower side towards zero and move the surface a little every dab).
        // Next to the surface (a sign change along an axis) the brush's value stays: the zero
        // level's crossings of the voxel's edges are where the brush put them, and any rescaling
        // that differs between the two ends of an edge moves its crossing. A gradient's length
        // (Russo & Smereka's sub-cell fix), let alone a one-sided slope across the surface, does
        // differ where a dab leaves the slopes unequal on the two sides: the value of the
        // shallower side is pulled towards zero and, redone by every dab over the same voxels,
        // the stroke lost a few % of its volume per ten dabs. The brushes keep the slope there
        // within a few % of a distance's (they move a distance field, and read the voxels
        // beyond, which are renormalised); only a field stretched far from one (a grab pulled
        // further than its radius) is rescaled, by its central-difference gradient.
        bool interface = false;
        for (long st : {sx, sy, 1L})
          interface = interface || (c[st] < 0) != inside || (c[-st] < 0) != inside;
        if (interface) {
          // The rescaled value is bounded by a voxel: the surface crosses an edge of this
          // voxel. (A field left flat by a long grab would otherwise be divided by a small
          // slope again by every dab that renormalises it.)
          const double g = central_slope(out, at).norm() / k.dx;
          if (g > 1e-6 && (g < kStretched || g > 1 / kStretched))
            result.v[size_t(at)] = clamp_band(std::clamp(v / g, -k.dx, k.dx), bg);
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
        slab.push_back(at);
      }
  });
  std::vector<long>& todo = scratch.todo;
  todo.clear();
  for (int n = 0; n < slabs; ++n)
    todo.insert(todo.end(), scratch.slab_todo[size_t(n)].begin(),
                scratch.slab_todo[size_t(n)].end());
  // The rest by fast marching outwards from what is known (each side of the surface on its own),
  // in order of distance: an eikonal solution consistent with the voxels around the mask.
  const double far = std::numeric_limits<double>::infinity();
  // A neighbour's distance if it has one on this side of the surface (reached or known).
  const auto side = [&](long n, bool inside) {
    const float u = result.v[size_t(n)];
    return state[size_t(n)] == 0 || (u < 0) != inside ? far : std::abs(double(u));
  };
  const auto tentative = [&](long at, bool inside) {
    return eikonal(std::min(side(at - sx, inside), side(at + sx, inside)),
                   std::min(side(at - sy, inside), side(at + sy, inside)),
                   std::min(side(at - 1, inside), side(at + 1, inside)), k.dx);
  };
  // Marching stops at the band's width on either side: beyond it the exterior is the
  // background and the interior keeps the brush's values (negative, as deep as they were).
  // The queue is a bucket queue (a quarter voxel a bucket) and a voxel is updated again
  // whenever a neighbour improves (label correcting, as Yatziv, Bartesaghi & Sapiro's untidy
  // fast marching but run to convergence): the result is the discrete eikonal solution, whatever
  // the order within a bucket, in time linear in the voxels.
  using Item = std::pair<double, long>;
  const double width = 0.25 * k.dx;
  const size_t buckets = size_t(double(bg) / width) + 2;
  if (scratch.buckets.size() < buckets) scratch.buckets.resize(buckets);
  for (auto& b : scratch.buckets) b.clear();
  std::vector<double>& best = scratch.best;
  best.resize(out.v.size());  // read only at voxels to compute
  for (long at : todo) best[size_t(at)] = far;
  size_t current = 0;
  const auto offer = [&](long at, double t) {
    if (!(t < best[size_t(at)] - 1e-9 * k.dx)) return;  // improvements only: it terminates
    best[size_t(at)] = t;
    if (t < bg) scratch.buckets[std::max(current, size_t(t / width))].emplace_back(t, at);
  };
  for (long at : todo) offer(at, tentative(at, out.v[size_t(at)] < 0));
  for (current = 0; current < buckets; ++current) {
    std::vector<Item>& bucket = scratch.buckets[current];
    for (size_t i = 0; i < bucket.size(); ++i) {  // grows as it goes
      const auto [u, at] = bucket[i];
      if (u != best[size_t(at)]) continue;  // superseded
      const bool inside = out.v[size_t(at)] < 0;
      state[size_t(at)] = 2;
      result.v[size_t(at)] = clamp_band(inside ? -u : u, bg);
      // A neighbour already as near as this voxel cannot get nearer through it.
      for (long n : {at - sx, at + sx, at - sy, at + sy, at - 1, at + 1})
        if (state[size_t(n)] != 1 && best[size_t(n)] > u && (out.v[size_t(n)] < 0) == inside)
          offer(n, tentative(n, inside));
    }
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
