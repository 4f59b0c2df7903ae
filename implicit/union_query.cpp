// Union queries over placed level sets: min of the members' signed distances, trilinear
// value + gradient from the 8 corners read through each level set's block table.
#include "implicit/union_query.h"

#if defined(__SSE2__)
#include <immintrin.h>
#endif
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/SVD>
#include <cmath>
#include <cstdint>
#include <limits>

#include "core/error.h"
#include "implicit/vdb_impl.h"

namespace leman::implicit {
namespace {

using Member = UnionQuery::Member;

// A member that may be the nearest at a point: its lower bound there and the stencil to sample.
struct Candidate {
  double bound;
  int m;
  float u, v, w;         // the point's fractions in its stencil
  const float* corner;   // the stencil's first value in its block
};

// The member's candidate at world point p, or false when its lower bound there is not below
// `threshold` (then its distance cannot be).
LEMAN_INLINE bool candidate(const Member& mb, int m, const Vec3& p, double threshold, Candidate& c) {
  const Vec3 ip = mb.index_from_world * p;
  const double fx = std::floor(ip.x()), fy = std::floor(ip.y()), fz = std::floor(ip.z());
  const int x = int(fx), y = int(fy), z = int(fz);
  const BlockTable::Entry* e = static_cast<const BlockTable*>(mb.table)->entry(x, y, z);
  if (!e) return false;  // only background there, never below the union's far distance
  // The block's bound, scaled by the least (positive values) or the most (negative ones) the
  // placement stretches.
  double lb = e->lower[BlockTable::sub_cell(x, y, z)];
  if (!mb.rigid) lb = lb >= 0 ? lb * mb.stretch_min : lb * mb.stretch_max;
  if (lb >= threshold) return false;
  c = {lb, m, float(ip.x() - fx), float(ip.y() - fy), float(ip.z() - fz),
       e->values + BlockTable::offset(x, y, z)};
  return true;
}

// Signed distance (world units) and world gradient of a candidate's member.
LEMAN_INLINE double evaluate(const Member& mb, const Candidate& c, Vec3& gradient) {
  float g[3];
  double d = trilinear_at(c.corner, c.u, c.v, c.w, g);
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

// Bit m of the result is set when the world box of member base + m holds p, for up to 64
// members from `base`, four boxes per comparison (UnionQuery::box_lanes_ layout). The boxes are
// in single precision: rounding is monotonic, so a point inside a box stays inside it.
LEMAN_INLINE uint64_t boxes_holding(const Vec3& p, const float* lanes, size_t members, size_t base) {
  const size_t groups = (std::min<size_t>(64, members - base) + 3) / 4;
  const float* g = lanes + base / 4 * 24;
  uint64_t mask = 0;
#if defined(__SSE2__)
  const __m128 x = _mm_set1_ps(float(p.x())), y = _mm_set1_ps(float(p.y())), z = _mm_set1_ps(float(p.z()));
  for (size_t k = 0; k < groups; ++k, g += 24) {
    __m128 in = _mm_and_ps(_mm_cmpge_ps(x, _mm_loadu_ps(g)), _mm_cmple_ps(x, _mm_loadu_ps(g + 4)));
    in = _mm_and_ps(in, _mm_and_ps(_mm_cmpge_ps(y, _mm_loadu_ps(g + 8)), _mm_cmple_ps(y, _mm_loadu_ps(g + 12))));
    in = _mm_and_ps(in, _mm_and_ps(_mm_cmpge_ps(z, _mm_loadu_ps(g + 16)), _mm_cmple_ps(z, _mm_loadu_ps(g + 20))));
    mask |= uint64_t(unsigned(_mm_movemask_ps(in))) << (4 * k);
  }
#else
  const float x = float(p.x()), y = float(p.y()), z = float(p.z());
  for (size_t k = 0; k < groups; ++k, g += 24)
    for (int l = 0; l < 4; ++l) {
      const bool in = (x >= g[l]) & (x <= g[4 + l]) & (y >= g[8 + l]) & (y <= g[12 + l]) &
                      (z >= g[16 + l]) & (z <= g[20 + l]);
      mask |= uint64_t(in) << (4 * k + size_t(l));
    }
#endif
  return mask;
}

// The one code path for single and batch queries, so both agree bit for bit. Muscles are
// visited lowest bound first, and a muscle whose lower bound is not below the best distance so
// far is never sampled (its distance cannot be smaller).
LEMAN_INLINE UnionSample sample(const Vec3& p, const std::vector<Member>& members,
                                const float* box_lanes, Candidate* cand, double far) {
  // cand holds one slot per member (sized by the caller): no allocation, no capacity checks.
  size_t count = 0;
  for (size_t base = 0; base < members.size(); base += 64)
    for (uint64_t mask = boxes_holding(p, box_lanes, members.size(), base); mask; mask &= mask - 1) {
      const size_t m = base + size_t(__builtin_ctzll(mask));
      count += candidate(members[m], int(m), p, far, cand[count]);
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
    const double d = evaluate(members[size_t(c.m)], c, gw);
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
                             const float* box_lanes, double far, Candidate* cand,
                             VecX& distance, Positions& gradient, VecXi& which) {
  for (long i = begin; i < end; ++i) {
    const UnionSample s = sample(world.row(i).transpose(), members, box_lanes, cand, far);
    distance[i] = s.distance;
    gradient.row(i) = s.gradient.transpose();
    which[i] = s.which;
  }
}

// Every member whose distance at p is below `threshold`, in member order.
LEMAN_WIDE void near_kernel(const Vec3& p, double threshold, const std::vector<Member>& members,
                            const float* box_lanes, std::vector<UnionSample>& out) {
  out.clear();
  for (size_t base = 0; base < members.size(); base += 64)
    for (uint64_t mask = boxes_holding(p, box_lanes, members.size(), base); mask; mask &= mask - 1) {
      const size_t m = base + size_t(__builtin_ctzll(mask));
      Candidate c;
      if (!candidate(members[m], int(m), p, threshold, c)) continue;
      Vec3 gw;
      const double d = evaluate(members[m], c, gw);
      if (d < threshold) out.push_back({d, gw, int(m)});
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
    mb.table = &placed_[i].level_set.impl().table;
    members_.push_back(mb);
    // World box of the 8 corners of the local box of stored voxels, padded by one voxel: a
    // stencil reaching past the outermost voxel still blends in its value. Outside it every
    // corner is the background.
    const Box3 lb = placed_[i].level_set.bounds().padded(placed_[i].level_set.voxel_size());
    Box3 wb;
    for (int c = 0; c < 8; ++c) {
      const Vec3 corner((c & 1) ? lb.max.x() : lb.min.x(), (c & 2) ? lb.max.y() : lb.min.y(),
                        (c & 4) ? lb.max.z() : lb.min.z());
      wb.extend(world_from_local[i] * corner);
    }
    world_boxes_.push_back(wb);
  }
  // Groups of four boxes: min x of each, max x, min y, max y, min z, max z. A slot past the last
  // member holds an empty box.
  box_lanes_.assign((placed_.size() + 3) / 4 * 24, 0.0f);
  for (size_t g = 0; g < box_lanes_.size() / 24; ++g)
    for (size_t l = 0; l < 4; ++l) {
      const size_t m = 4 * g + l;
      float* lane = box_lanes_.data() + 24 * g + l;
      for (int a = 0; a < 3; ++a) {
        lane[8 * a] = m < placed_.size() ? float(world_boxes_[m].min[a]) : 1.0f;
        lane[8 * a + 4] = m < placed_.size() ? float(world_boxes_[m].max[a]) : -1.0f;
      }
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
  sample_range(p, 0, 1, members_, box_lanes_.data(), far_, cand.data(), d, g, w);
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
    sample_range(world, r.begin(), r.end(), members, box_lanes_.data(), far_, cand.data(), distance,
                 gradient, which);
  });
}

void UnionQuery::near(const Vec3& p, double threshold, std::vector<UnionSample>& out) const {
  near_kernel(p, threshold, members_, box_lanes_.data(), out);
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
