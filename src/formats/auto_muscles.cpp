#include "formats/auto_muscles.h"

#include <algorithm>
#include <cmath>
#include <unordered_set>

#include <Eigen/Eigenvalues>

#include "core/error.h"
#include "implicit/superquadric.h"
#include "mesh/closest.h"

namespace leman::model {
namespace {

constexpr double kMaxAxis = 10.0;  // the scene reader's largest semi-axis (m)

// Signed distance to a closed, outward-oriented mesh: the closest point's distance, negative
// where the point lies behind the surface's (interpolated vertex) normal there.
class SignedSurface {
 public:
  explicit SignedSurface(const mesh::TriMesh& m)
      : closest_(m.vertices, m.triangles), normals_(mesh::vertex_normals(m.vertices, m.triangles)), tris_(m.triangles) {}
  double operator()(const Vec3& p) const {
    const mesh::SurfacePoint sp = closest_.closest(p);
    Vec3 n = Vec3::Zero();
    for (int k = 0; k < 3; ++k) n += sp.bary[k] * Vec3(normals_.row(tris_(sp.triangle, k)));
    return (p - sp.point).dot(n) < 0 ? -sp.distance : sp.distance;
  }

 private:
  mesh::ClosestPoint closest_;
  Positions normals_;
  Triangles tris_;
};

// A superquadric in the world: centre, frame (columns: local x, y, z) and shape.
struct Placed {
  Vec3 centre = Vec3::Zero();
  Mat3 frame = Mat3::Identity();
  implicit::Superquadric shape;
};

// Principal axes of a point set, the largest spread as local z; right-handed.
Mat3 principal_frame(const std::vector<Vec3>& pts, const Vec3& mean) {
  Mat3 cov = Mat3::Zero();
  for (const Vec3& p : pts) cov += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Mat3> es(cov);
  Mat3 f;
  f.col(0) = es.eigenvectors().col(1);
  f.col(1) = es.eigenvectors().col(0);
  f.col(2) = es.eigenvectors().col(2);
  if (f.determinant() < 0) f.col(1) = -f.col(1);
  return f;
}

double percentile(std::vector<double> v, double q) {
  const size_t k = std::min(v.size() - 1, size_t(q * double(v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + long(k), v.end());
  return v[k];
}

// The box of the points in `frame` (3rd-97th percentiles): centre and half extents.
void box_in_frame(const std::vector<Vec3>& pts, const Vec3& origin, const Mat3& frame, Vec3& centre, Vec3& half) {
  Vec3 lo, hi;
  for (int k = 0; k < 3; ++k) {
    std::vector<double> u;
    u.reserve(pts.size());
    for (const Vec3& p : pts) u.push_back(frame.col(k).dot(p - origin));
    lo[k] = percentile(u, 0.03);
    hi[k] = percentile(u, 0.97);
  }
  centre = origin + frame * (0.5 * (lo + hi));
  half = 0.5 * (hi - lo);
}

// Unit-shape surface samples (semi-axes 1) for the superquadric's exponents.
std::vector<Vec3> unit_samples(const implicit::Superquadric& s) {
  implicit::Superquadric unit = s;
  unit.axes = Vec3::Ones();
  std::vector<Vec3> out;
  const int rings = 9, around = 16;
  for (int i = 0; i <= rings; ++i) {
    const double eta = -M_PI / 2 + M_PI * double(i) / rings;
    for (int k = 0; k < ((i == 0 || i == rings) ? 1 : around); ++k)
      out.push_back(implicit::surface_point(unit, eta, -M_PI + 2 * M_PI * double(k) / around));
  }
  return out;
}

// Whether every surface sample of the muscle lies `inset` inside the skin; `cut` gets, per
// axis, how much shorter it should be for the samples along it that do not.
bool inside(const Placed& m, const std::vector<Vec3>& unit, const SignedSurface& skin, double inset, Vec3& cut) {
  cut.setZero();
  bool ok = true;
  for (const Vec3& u : unit) {
    const double v = skin(m.centre + m.frame * u.cwiseProduct(m.shape.axes)) + inset;
    if (v <= 0) continue;
    ok = false;
    for (int k = 0; k < 3; ++k) cut[k] = std::max(cut[k], v * std::abs(u[k]));  // the excess goes to the axes it lies along
  }
  return ok;
}

// Shrinks the muscle's semi-axes until every surface sample lies `inset` inside the skin: axis
// by axis first (keeping what fits), else all together (bisection on one scale). Returns false
// when an axis would fall below `min_axis` or the centre is not inside.
bool shrink_inside(Placed& m, const SignedSurface& skin, double inset, double min_axis) {
  if (skin(m.centre) > -(inset + min_axis)) return false;
  const std::vector<Vec3> unit = unit_samples(m.shape);
  const Vec3 start = m.shape.axes;
  Vec3 cut;
  for (int it = 0; it < 40; ++it) {
    if (inside(m, unit, skin, inset, cut)) return true;
    bool thin = false;
    for (int k = 0; k < 3; ++k) {
      const double a = m.shape.axes[k];
      m.shape.axes[k] = a - std::min(cut[k] * 1.05 + 1e-3 * a, 0.3 * a);
      thin = thin || m.shape.axes[k] < min_axis;
    }
    if (thin) break;
  }
  double lo = 0, hi = 1;
  for (int it = 0; it < 14; ++it) {
    m.shape.axes = 0.5 * (lo + hi) * start;
    (inside(m, unit, skin, inset, cut) ? lo : hi) = 0.5 * (lo + hi);
  }
  m.shape.axes = lo * start;
  return m.shape.axes.minCoeff() >= min_axis;
}

// The muscle in the frame of joint `link` at rest.
Muscle muscle_on(const Placed& p, const std::string& name, const std::string& link, const Iso3& link_rest) {
  Muscle m;
  m.name = name;
  m.link = link;
  m.shape = p.shape;
  m.shape.axes = m.shape.axes.cwiseMin(kMaxAxis);
  m.position = link_rest.inverse() * p.centre;
  m.rotation = euler_xyz_deg_of(link_rest.linear().transpose() * p.frame);
  return m;
}

std::string unique_name(std::unordered_set<std::string>& used, std::string name) {
  const std::string base = name;
  for (int k = 2; !used.insert(name).second; ++k) name = base + "_" + std::to_string(k);
  return name;
}

// A rigid muscle filling the skin points a joint owns.
bool fit_rigid(const std::vector<Vec3>& pts, const SignedSurface& skin, const MuscleFitOptions& opt, Placed& out) {
  Vec3 mean = Vec3::Zero();
  for (const Vec3& p : pts) mean += p;
  mean /= double(pts.size());
  out.frame = principal_frame(pts, mean);
  Vec3 half;
  box_in_frame(pts, mean, out.frame, out.centre, half);
  if (skin(mean) < skin(out.centre)) out.centre = mean;  // the deeper of the two (a figure's box
                                                          // centre can lie between its legs)
  out.shape.e1 = 0.8;
  out.shape.e2 = 1.0;
  out.shape.axes = (half.array() - opt.fat).cwiseMax(2 * opt.voxel);
  return shrink_inside(out, skin, opt.fat + 0.5 * opt.voxel, 2 * opt.voxel);
}

// Muscles for the points: one, or when none fits (a region too bent for one superquadric, e.g.
// a whole figure on one joint), one per half along the points' longest axis, `depth` times over.
void fit_parts(const std::vector<Vec3>& pts, const SignedSurface& skin, const MuscleFitOptions& opt, int depth,
               std::vector<Placed>& out) {
  Placed p;
  if (fit_rigid(pts, skin, opt, p)) {
    out.push_back(p);
    return;
  }
  if (depth == 0 || pts.size() < size_t(8 * opt.min_points)) return;
  Vec3 mean = Vec3::Zero();
  for (const Vec3& q : pts) mean += q;
  mean /= double(pts.size());
  const Vec3 axis = principal_frame(pts, mean).col(2);
  std::vector<double> t;
  for (const Vec3& q : pts) t.push_back(axis.dot(q - mean));
  const double mid = percentile(t, 0.5);
  std::vector<Vec3> half[2];
  for (size_t i = 0; i < pts.size(); ++i) half[t[i] < mid ? 0 : 1].push_back(pts[i]);
  for (const auto& h : half) fit_parts(h, skin, opt, depth - 1, out);
}

// A spanning muscle over the blend region of joint j and its parent: along the limb through the
// joint, from the region's start (on the parent) to its end (on j).
bool fit_span(const std::vector<Vec3>& pts, const Vec3& axis, const Vec3& joint, const SignedSurface& skin,
              const MuscleFitOptions& opt, Placed& out, Vec3& origin, Vec3& insertion) {
  Mat3 f;
  f.col(2) = axis;
  f.col(0) = axis.unitOrthogonal();
  f.col(1) = f.col(2).cross(f.col(0));
  Vec3 centre, half;
  box_in_frame(pts, joint, f, centre, half);
  half[2] = std::max(half[2], 2 * opt.voxel);
  out.frame = f;
  out.centre = centre;
  out.shape.e1 = 1.0;
  out.shape.e2 = 1.0;
  out.shape.axes = Vec3(half[0] - opt.fat, half[1] - opt.fat, half[2]).cwiseMax(2 * opt.voxel);
  origin = centre - half[2] * axis;
  insertion = centre + half[2] * axis;
  return shrink_inside(out, skin, opt.fat + 0.5 * opt.voxel, 2 * opt.voxel);
}

// The direction of joint j's bone: toward its children's mean, else along its skin's spread.
Vec3 bone_direction(const Skeleton& sk, const std::vector<Iso3>& rest, int j, const std::vector<Vec3>& own) {
  Vec3 sum = Vec3::Zero();
  int n = 0;
  for (size_t c = 0; c < sk.joints.size(); ++c)
    if (sk.joints[c].parent == j) {
      sum += rest[c].translation();
      ++n;
    }
  const Vec3 o = rest[size_t(j)].translation();
  if (n > 0 && (sum / n - o).norm() > 1e-9) return (sum / n - o).normalized();
  if (own.size() >= 3) {
    Vec3 mean = Vec3::Zero();
    for (const Vec3& p : own) mean += p;
    mean /= double(own.size());
    Vec3 d = principal_frame(own, mean).col(2);
    return d.dot(mean - o) < 0 ? -d : d;
  }
  return Vec3::UnitY();
}

}  // namespace

std::vector<Muscle> fit_muscles(const Skeleton& sk, const SkinRest& skin, const mesh::TriMesh& source,
                                const SkinWeights& weights, const MuscleFitOptions& opt, MuscleFitReport* report) {
  check(opt.fat >= 0 && opt.voxel > 0, "muscles: bad fat thickness or voxel size");
  check(skin.anchor_link.size() == skin.mesh.vertices.rows(), "muscles: the skin has no anchors");
  MuscleFitReport rep;
  const SignedSurface surface(skin.mesh);
  const std::vector<Iso3> rest = sk.forward(sk.rest_pose());
  const size_t nj = sk.joints.size();
  std::vector<std::vector<Vec3>> own(nj);
  for (long i = 0; i < skin.mesh.vertices.rows(); ++i) own[size_t(skin.anchor_link[i])].push_back(skin.mesh.vertices.row(i));
  std::vector<Muscle> out;
  std::unordered_set<std::string> used;
  for (size_t j = 0; j < nj; ++j) {
    if (own[j].size() < size_t(opt.min_points)) {
      if (!own[j].empty()) ++rep.skipped;
      continue;
    }
    std::vector<Placed> parts;
    fit_parts(own[j], surface, opt, 3, parts);
    if (parts.empty()) ++rep.skipped;
    for (const Placed& p : parts) {
      out.push_back(muscle_on(p, unique_name(used, sk.joints[j].name), sk.joints[j].name, rest[j]));
      ++rep.rigid;
    }
  }
  // Blend regions: source vertices weighted on both a joint and its parent (one pass).
  std::vector<std::vector<Vec3>> blends(nj);
  for (long v = 0; v < source.vertices.rows(); ++v)
    for (int k = weights.start[size_t(v)]; k < weights.start[size_t(v) + 1]; ++k) {
      const int j = weights.joint[size_t(k)];
      const int parent = sk.joints[size_t(j)].parent;
      if (weights.weight[size_t(k)] >= opt.crossing && parent >= 0 && weights.of(v, parent) >= opt.crossing)
        blends[size_t(j)].push_back(source.vertices.row(v));
    }
  for (size_t j = 0; j < nj; ++j) {
    const int parent = sk.joints[j].parent;
    const std::vector<Vec3>& blend = blends[j];
    if (parent < 0 || blend.size() < size_t(opt.min_points)) continue;
    const Vec3 o = rest[j].translation();
    const Vec3 up = o - rest[size_t(parent)].translation();
    Vec3 axis = bone_direction(sk, rest, int(j), own[j]);
    if (up.norm() > 1e-9) axis = (axis + up.normalized()).norm() > 1e-6 ? Vec3((axis + up.normalized()).normalized()) : axis;
    Placed p;
    Vec3 origin, insertion;
    if (!fit_span(blend, axis, o, surface, opt, p, origin, insertion) || (insertion - origin).norm() < 1e-3) {
      ++rep.skipped;
      continue;
    }
    const std::string& pn = sk.joints[size_t(parent)].name;
    Muscle m = muscle_on(p, unique_name(used, pn + "_" + sk.joints[j].name + "_span"), pn, rest[size_t(parent)]);
    Span s;
    s.origin = rest[size_t(parent)].inverse() * origin;
    s.insertion_link = sk.joints[j].name;
    s.insertion = rest[j].inverse() * insertion;
    m.span = s;
    out.push_back(m);
    ++rep.spanning;
  }
  if (out.empty()) {  // nothing fitted a joint: one muscle for the whole figure
    std::vector<Vec3> all;
    for (long i = 0; i < skin.mesh.vertices.rows(); ++i) all.push_back(skin.mesh.vertices.row(i));
    Placed p;
    if (fit_rigid(all, surface, opt, p)) {
      out.push_back(muscle_on(p, unique_name(used, "body"), sk.joints[0].name, rest[0]));
      ++rep.rigid;
    }
  }
  if (report) *report = rep;
  return out;
}

}  // namespace leman::model
