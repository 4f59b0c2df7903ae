// Brush curves, strengths, dab spacing and symmetry (formulas in brush.h).
#include "implicit/brush.h"

#include <cmath>

#include "core/error.h"

namespace leman::implicit {
namespace {

struct Named {
  Brush brush;
  const char* name;
};
constexpr Named kBrushes[] = {
    {Brush::draw, "draw"},       {Brush::carve, "carve"},      {Brush::inflate, "inflate"},
    {Brush::deflate, "deflate"}, {Brush::smooth, "smooth"},    {Brush::flatten, "flatten"},
    {Brush::pinch, "pinch"},     {Brush::crease, "crease"},    {Brush::grab, "grab"},
    {Brush::add, "add"},         {Brush::subtract, "subtract"}};

bool displaces(Brush b) {
  return b == Brush::draw || b == Brush::carve || b == Brush::inflate || b == Brush::deflate ||
         b == Brush::crease;
}

}  // namespace

Brush parse_brush(const std::string& name) {
  std::string all;
  for (const Named& n : kBrushes) {
    if (name == n.name) return n.brush;
    all += std::string(all.empty() ? "" : ", ") + n.name;
  }
  throw Error("unknown brush '" + name + "' (expected one of " + all + ")");
}

const char* brush_name(Brush b) {
  for (const Named& n : kBrushes)
    if (n.brush == b) return n.name;
  return "?";
}

Falloff parse_falloff(const std::string& name) {
  if (name == "smooth") return Falloff::smooth;
  if (name == "sphere") return Falloff::sphere;
  if (name == "sharp") return Falloff::sharp;
  if (name == "constant") return Falloff::constant;
  throw Error("unknown falloff '" + name + "' (expected smooth, sphere, sharp or constant)");
}

const char* falloff_name(Falloff f) {
  switch (f) {
    case Falloff::smooth:
      return "smooth";
    case Falloff::sphere:
      return "sphere";
    case Falloff::sharp:
      return "sharp";
    case Falloff::constant:
      return "constant";
  }
  return "?";
}

void check_settings(const BrushSettings& b) {
  check(b.radius > 0 && std::isfinite(b.radius),
        "sculpt: the brush radius must be positive, got " + std::to_string(b.radius) + " m");
  check(b.strength > 0 && b.strength <= 1,
        "sculpt: the strength must be within (0, 1], got " + std::to_string(b.strength));
  check(b.spacing > 0 && b.spacing <= 4,
        "sculpt: the dab spacing must be within (0, 4] radii, got " + std::to_string(b.spacing));
}

double falloff(Falloff f, double q) {
  if (!(q < 1)) return 0;  // also NaN
  const double p = 1 - std::max(q, 0.0);
  switch (f) {
    case Falloff::smooth:
      return p * p * (3 - 2 * p);
    case Falloff::sphere:
      return std::sqrt(std::max(0.0, 2 * p - p * p));
    case Falloff::sharp:
      return p * p;
    case Falloff::constant:
      return 1;
  }
  return 0;
}

double falloff_moment(Falloff f) {
  // Integral of f(q) q dq over [0, 1], in closed form (p = 1 - q).
  switch (f) {
    case Falloff::smooth:
      return 0.15;  // integral of (3p^2 - 2p^3)(1 - p) dp = 1 - 5/4 + 2/5
    case Falloff::sphere:
      return 1.0 / 3;  // integral of sqrt(1 - q^2) q dq
    case Falloff::sharp:
      return 1.0 / 12;  // integral of p^2 (1 - p) dp
    case Falloff::constant:
      return 0.5;
  }
  return 0;
}

double overlap(Falloff f, double spacing) {
  // Blender's integrate_overlap(): dabs at i * spacing along a line, the sum of their falloffs
  // at a point x of the line, largest over x in one period (sampled finely).
  const int samples = 64;
  const int reach = int(std::ceil(1 / spacing)) + 1;
  double best = 1;
  for (int s = 0; s <= samples; ++s) {
    const double x = spacing * s / samples;
    double sum = 0;
    for (int i = -reach; i <= reach; ++i) sum += falloff(f, std::abs(x - i * spacing));
    best = std::max(best, sum);
  }
  return best;
}

double dab_amplitude(const BrushSettings& b, double pressure) {
  if (!displaces(b.brush)) return 0;
  const double a =
      kDisplacementScale * b.strength * pressure * b.radius / overlap(b.falloff, b.spacing);
  return b.brush == Brush::crease ? 0.5 * a : a;
}

double dab_fraction(const BrushSettings& b, double pressure) {
  switch (b.brush) {
    case Brush::smooth:
      return b.strength * pressure;
    case Brush::flatten:
      return b.strength * pressure / overlap(b.falloff, b.spacing);
    case Brush::pinch:
    case Brush::crease:
      return kPinchScale * b.strength * pressure / overlap(b.falloff, b.spacing);
    default:
      return 0;
  }
}

std::optional<double> swept_volume(const BrushSettings& b, const std::vector<Dab>& dabs) {
  check_settings(b);
  double sign = 0;
  if (b.brush == Brush::draw || b.brush == Brush::inflate) sign = 1;
  if (b.brush == Brush::carve || b.brush == Brush::deflate) sign = -1;
  if (sign == 0) return std::nullopt;
  // Each dab displaces the surface by A f(r / R) over the disc r < R: 2 pi A R^2 m1.
  double v = 0;
  for (const Dab& d : dabs)
    v += 2 * M_PI * dab_amplitude(b, d.pressure) * b.radius * b.radius * falloff_moment(b.falloff);
  return sign * v;
}

std::optional<double> swept_volume(const BrushSettings& b, const std::vector<Dab>& dabs,
                                   const LevelSet& surface) {
  check(surface.valid(), "sculpt: the swept volume needs a level set");
  const std::optional<double> flat = swept_volume(b, dabs);
  if (!flat) return std::nullopt;
  const double sign = *flat < 0 ? -1 : 1;
  const double dx = surface.voxel_size(), R = b.radius;
  const bool along_area_normal = b.brush == Brush::draw || b.brush == Brush::carve;
  // The brush's box sampled a voxel apart, its points' distances and normals in one query.
  const int n = int(std::ceil(R / dx)) + 2;
  Positions pts(long(2 * n + 1) * (2 * n + 1) * (2 * n + 1), 3);
  VecX phi;
  Positions grad;
  double total = 0;
  for (const Dab& d : dabs) {
    Vec3 c = d.centre;
    if (b.snap_to_surface) {
      // Newton's steps onto the zero level, as the session snaps a dab.
      Positions at = c.transpose();
      for (int it = 0; it < 8; ++it) {
        surface.query(at, phi, grad);
        const double g2 = grad.row(0).squaredNorm();
        if (it == 0 && !(std::abs(phi[0]) < std::min(R, surface.exterior_width()))) break;
        if (!(g2 > 1e-12)) break;
        const Vec3 next = at.row(0).transpose() - phi[0] * grad.row(0).transpose() / g2;
        if ((next - d.centre).norm() > R) break;
        at.row(0) = next.transpose();
        c = next;
      }
    }
    long k = 0;
    for (int i = -n; i <= n; ++i)
      for (int j = -n; j <= n; ++j)
        for (int l = -n; l <= n; ++l) pts.row(k++) = (c + Vec3(i, j, l) * dx).transpose();
    surface.query(pts, phi, grad);
    // The area normal: the falloff-weighted mean normal of the points next to the surface.
    Vec3 N = Vec3::Zero();
    for (long p = 0; p < pts.rows(); ++p) {
      const double w = falloff(b.falloff, (pts.row(p).transpose() - c).norm() / R);
      const double gn = grad.row(p).norm();
      if (w > 0 && gn > 0 && std::abs(phi[p]) < dx)
        N += w * (1 - std::abs(phi[p]) / dx) * grad.row(p).transpose() / gn;
    }
    if (N.norm() == 0) continue;  // the dab meets no surface: it moves nothing
    N.normalize();
    // The coarea formula: the integral over the volume of g delta(phi) |grad phi| is the
    // integral of g over the surface; delta a hat of half-width 1.5 voxels.
    const double eps = 1.5 * dx, A = dab_amplitude(b, d.pressure);
    double sum = 0;
    for (long p = 0; p < pts.rows(); ++p) {
      const double delta = std::max(0.0, 1 - std::abs(phi[p]) / eps) / eps;
      if (delta == 0) continue;
      const double w = falloff(b.falloff, (pts.row(p).transpose() - c).norm() / R);
      if (w == 0) continue;
      const double gn = grad.row(p).norm();
      const double cosine =
          along_area_normal ? (gn > 0 ? N.dot(grad.row(p).transpose()) / gn : 0) : 1;
      sum += A * w * cosine * delta * gn;
    }
    total += sum * dx * dx * dx;
  }
  return sign * total;
}

DabSpacer::DabSpacer(double spacing) : spacing_(spacing) {
  check(spacing > 0 && std::isfinite(spacing), "sculpt: the dab spacing must be positive (m)");
}

void DabSpacer::extend(const Vec3& point, std::vector<Dab>& dabs) {
  check(point.allFinite(), "sculpt: a stroke's path point is not finite");
  if (!started_) {
    started_ = true;
    first_ = last_ = point;
    to_next_ = spacing_;
    dabs.push_back({point, Vec3::Zero(), 1.0});
    return;
  }
  const Vec3 a = last_, ab = point - a;
  const double length = ab.norm();
  if (length == 0) return;
  double t = to_next_;
  for (; t <= length; t += spacing_) {
    const Vec3 c = a + ab * (t / length);
    dabs.push_back({c, c - first_, 1.0});
  }
  to_next_ = t - length;
  last_ = point;
}

void DabSpacer::extend(const std::vector<Vec3>& points, std::vector<Dab>& dabs) {
  for (const Vec3& p : points) extend(p, dabs);
}

std::vector<Dab> lay_dabs(const std::vector<Vec3>& path, double spacing) {
  DabSpacer spacer(spacing);
  std::vector<Dab> dabs;
  spacer.extend(path, dabs);
  return dabs;
}

std::vector<int> mirror_masks(const Symmetry& s) {
  const int enabled = (s.x ? 1 : 0) | (s.y ? 2 : 0) | (s.z ? 4 : 0);
  std::vector<int> masks{0};
  for (int m = 1; m < 8; ++m)
    if ((m & enabled) == m) masks.push_back(m);
  return masks;
}

Vec3 mirror_point(const Vec3& p, int mask, const Vec3& centre) {
  Vec3 q = p;
  for (int a = 0; a < 3; ++a)
    if (mask & (1 << a)) q[a] = 2 * centre[a] - p[a];
  return q;
}

std::vector<Dab> mirrored(const Dab& dab, const Symmetry& s) {
  std::vector<Dab> out;
  for (int mask : mirror_masks(s)) {
    Dab d = dab;
    d.centre = mirror_point(dab.centre, mask, s.centre);
    for (int a = 0; a < 3; ++a)
      if (mask & (1 << a)) d.displacement[a] = -dab.displacement[a];
    out.push_back(d);
  }
  return out;
}

}  // namespace leman::implicit
