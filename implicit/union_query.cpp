// Union queries over placed level sets: min of the members' signed distances, trilinear
// value + gradient from the 8 corners read through each level set's block table.
#include "implicit/union_query.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/SVD>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "implicit/vdb_impl.h"

namespace leman::implicit {
namespace {

using Member = UnionQuery::Member;

// Signed distance (world units) and world gradient of one member at index-space point ip.
LEMAN_INLINE double evaluate(const Member& mb, const Vec3& ip, Vec3& gradient) {
  float g[3];
  double d = trilinear(*static_cast<const LeafTable*>(mb.table), ip.x(), ip.y(), ip.z(), g);
  const Vec3 gi(g[0], g[1], g[2]);
  gradient = mb.gradient_to_world * gi;
  if (!mb.rigid) {
    // First-order distance under the stretch; the gradient keeps the local one's length.
    const double gln = gi.norm() * mb.inv_dx, gwn = gradient.norm();
    if (gwn > 1e-12) {
      d *= gln / gwn;
      gradient *= gln / gwn;
    }
  }
  return d;
}

struct Candidate {
  double bound;
  int m;
  Vec3 index;  // the point in the member's index space
};

// A lower bound of the member's world distance at index-space point ip: the level set's coarse
// bound, scaled by the least (positive values) or the most (negative ones) the placement stretches.
LEMAN_INLINE double lower_bound(const Member& mb, const Vec3& ip) {
  const double lb = static_cast<const LowerBounds*>(mb.lower)->at(ip.x(), ip.y(), ip.z());
  if (mb.rigid) return lb;
  return lb >= 0 ? lb * mb.stretch_min : lb * mb.stretch_max;
}

// The one code path for single and batch queries, so both agree bit for bit. Muscles are
// visited lowest bound first, and a muscle whose lower bound is not below the best distance so
// far is never sampled (its distance cannot be smaller).
LEMAN_INLINE UnionSample sample(const Vec3& p, const std::vector<Member>& members,
                          const std::vector<Box3>& boxes, Candidate* cand, double far) {
  // cand holds one slot per member (sized by the caller): no allocation, no capacity checks.
  size_t count = 0;
  for (size_t m = 0; m < members.size(); ++m) {
    if (!boxes[m].contains(p)) continue;
    const Vec3 q = members[m].index_from_world * p;
    const double lb = lower_bound(members[m], q);
    if (lb >= far) continue;  // only background there
    cand[count++] = {lb, int(m), q};
  }
  // Insertion sort by (bound, index): a handful of entries, deterministic order.
  for (size_t i = 1; i < count; ++i)
    for (size_t j = i; j > 0 && (cand[j].bound < cand[j - 1].bound ||
                                 (cand[j].bound == cand[j - 1].bound && cand[j].m < cand[j - 1].m));
         --j)
      std::swap(cand[j], cand[j - 1]);
  UnionSample best;
  best.distance = far;
  for (size_t i = 0; i < count; ++i) {
    const Candidate& c = cand[i];
    if (c.bound >= best.distance) break;
    Vec3 gw;
    const double d = evaluate(members[size_t(c.m)], c.index, gw);
    if (d < best.distance) {
      best.distance = d;
      best.which = c.m;
      best.gradient = gw;
    }
  }
  return best;
}

// The batch kernel over points [begin, end) of `world`, for batch and single queries alike.
LEMAN_WIDE void sample_range(const Positions& world, long begin, long end, const std::vector<Member>& members,
                             const std::vector<Box3>& boxes, double far, Candidate* cand,
                             VecX& distance, Positions& gradient, VecXi& which) {
  for (long i = begin; i < end; ++i) {
    const UnionSample s = sample(world.row(i).transpose(), members, boxes, cand, far);
    distance[i] = s.distance;
    gradient.row(i) = s.gradient.transpose();
    which[i] = s.which;
  }
}

}  // namespace

UnionQuery::UnionQuery(std::vector<Placed> placed) : placed_(std::move(placed)) {
  far_ = 1e30;
  for (const auto& p : placed_) {
    check(p.level_set.valid(), "union query: a muscle has no level set");
    far_ = std::min(far_, p.level_set.exterior_width());
  }
  if (placed_.empty()) far_ = 1.0;
  std::vector<Aff3> xf;
  for (const auto& p : placed_) xf.push_back(p.world_from_local);
  set_transforms(xf);
}

void UnionQuery::set_transforms(const std::vector<Aff3>& world_from_local) {
  check(world_from_local.size() == placed_.size(), "union query: transform count mismatch");
  world_boxes_.clear();
  members_.clear();
  for (size_t i = 0; i < placed_.size(); ++i) {
    placed_[i].world_from_local = world_from_local[i];
    const Mat3 A = world_from_local[i].linear();
    Member mb;
    const Aff3 local_from_world = world_from_local[i].inverse();
    mb.inv_dx = 1.0 / placed_[i].level_set.voxel_size();
    mb.index_from_world = Eigen::Scaling(mb.inv_dx) * local_from_world;
    mb.gradient_to_world = local_from_world.linear().transpose() * mb.inv_dx;
    mb.rigid = (A.transpose() * A - Mat3::Identity()).cwiseAbs().maxCoeff() < 1e-9;
    const Vec3 sv = mb.rigid ? Vec3(1, 1, 1) : Vec3(Eigen::JacobiSVD<Mat3>(A).singularValues());
    mb.stretch_min = sv.minCoeff();
    mb.stretch_max = sv.maxCoeff();
    mb.lower = &placed_[i].level_set.impl().lower;
    mb.table = &placed_[i].level_set.impl().table;
    members_.push_back(mb);
    // World box of the local band box's 8 corners, shrunk by nothing: outside it the value is
    // the background (+band) anyway.
    const Box3 lb = placed_[i].level_set.bounds();
    Box3 wb;
    for (int c = 0; c < 8; ++c) {
      const Vec3 corner((c & 1) ? lb.max.x() : lb.min.x(), (c & 2) ? lb.max.y() : lb.min.y(),
                        (c & 4) ? lb.max.z() : lb.min.z());
      wb.extend(world_from_local[i] * corner);
    }
    world_boxes_.push_back(wb);
  }
}

Box3 UnionQuery::bounds() const {
  Box3 b;
  for (const auto& w : world_boxes_) b.extend(w);
  return b;
}

namespace {

// Candidate slots, one per member, for one range of points: on the stack for up to 64 muscles.
class CandidateSlots {
 public:
  explicit CandidateSlots(size_t members) : heap_(members > kStack ? members : 0) {}
  Candidate* data() { return heap_.empty() ? stack_ : heap_.data(); }

 private:
  static constexpr size_t kStack = 64;
  Candidate stack_[kStack];
  std::vector<Candidate> heap_;
};

}  // namespace

UnionSample UnionQuery::query(const Vec3& world) const {
  CandidateSlots cand(members_.size());
  const Positions p = world.transpose();
  VecX d(1);
  Positions g(1, 3);
  VecXi w(1);
  sample_range(p, 0, 1, members_, world_boxes_, far_, cand.data(), d, g, w);
  return {d[0], g.row(0).transpose(), w[0]};
}

void UnionQuery::query(const Positions& world, VecX& distance, Positions& gradient,
                       VecXi& which) const {
  const long n = world.rows();
  distance.resize(n);
  gradient.resize(n, 3);
  which.resize(n);
  query_rows(world, n, distance, gradient, which);
}

void UnionQuery::query_rows(const Positions& world, long count, VecX& distance, Positions& gradient,
                            VecXi& which) const {
  check(count >= 0 && count <= world.rows(), "union query: row count out of range");
  if (distance.size() < count) distance.resize(count);
  if (gradient.rows() < count) gradient.resize(count, 3);
  if (which.size() < count) which.resize(count);
  const auto& members = members_;
  tbb::parallel_for(tbb::blocked_range<long>(0, count, 256), [&](const tbb::blocked_range<long>& r) {
    CandidateSlots cand(members.size());
    sample_range(world, r.begin(), r.end(), members, world_boxes_, far_, cand.data(), distance, gradient, which);
  });
}

void UnionQuery::near(const Vec3& p, double threshold, std::vector<UnionSample>& out) const {
  out.clear();
  for (size_t m = 0; m < placed_.size(); ++m) {
    if (!world_boxes_[m].contains(p)) continue;
    const Member& mb = members_[m];
    const Vec3 q = mb.index_from_world * p;
    if (lower_bound(mb, q) >= threshold) continue;
    Vec3 gw;
    const double d = evaluate(mb, q, gw);
    if (d >= threshold) continue;
    out.push_back({d, gw, int(m)});
  }
}

void UnionQuery::closest_points(const Positions& world, Positions& closest, VecXi& which) const {
  VecX d;
  Positions g;
  query(world, d, g, which);
  closest = world;
  for (long i = 0; i < world.rows(); ++i) {
    const double gn = g.row(i).norm();
    if (which[i] >= 0 && gn > 1e-12) closest.row(i) -= d[i] * g.row(i) / gn;
  }
}

void UnionQuery::distance(const Positions& world, VecX& distance) const {
  Positions g;
  VecXi w;
  query(world, distance, g, w);
}

}  // namespace leman::implicit
