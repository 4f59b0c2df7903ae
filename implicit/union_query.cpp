// Union queries over placed level sets: min of the members' signed distances, trilinear
// value + gradient from the 8 corners, one accessor per muscle per thread.
#include "implicit/union_query.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "core/error.h"
#include "implicit/vdb_impl.h"

namespace leman::implicit {
namespace {

// Unregistered accessors: the grids are immutable, and registration takes a lock per accessor.
using Accessor = openvdb::tree::ValueAccessor<const openvdb::FloatTree, false>;

struct Member {
  Iso3 local_from_world;
  double inv_dx;
  Box3 surface;  // local box that holds the zero level: the distance to it bounds the SDF below
};

struct Candidate {
  double bound;
  int m;
  Vec3 local;
};

// Distance from q to box b (0 inside): a lower bound of the signed distance to a surface in b.
inline double box_distance(const Vec3& q, const Box3& b) {
  const Vec3 d = (b.min - q).cwiseMax(q - b.max).cwiseMax(0.0);
  return d.norm();
}

// The one code path for single and batch queries, so both agree bit for bit. Muscles are
// visited nearest-box first, and a muscle whose box is farther than the best distance so far is
// never sampled (its distance cannot be smaller).
inline UnionSample sample(const Vec3& p, const std::vector<Member>& members,
                          const std::vector<Box3>& boxes, std::vector<Accessor>& accessors,
                          std::vector<Candidate>& cand, double far) {
  cand.clear();
  for (size_t m = 0; m < members.size(); ++m) {
    if (!boxes[m].contains(p)) continue;
    const Vec3 q = members[m].local_from_world * p;
    cand.push_back({box_distance(q, members[m].surface), int(m), q});
  }
  // Insertion sort by (bound, index): a handful of entries, deterministic order.
  for (size_t i = 1; i < cand.size(); ++i)
    for (size_t j = i; j > 0 && (cand[j].bound < cand[j - 1].bound ||
                                 (cand[j].bound == cand[j - 1].bound && cand[j].m < cand[j - 1].m));
         --j)
      std::swap(cand[j], cand[j - 1]);
  UnionSample best;
  best.distance = far;
  for (const Candidate& c : cand) {
    if (c.bound >= best.distance) break;
    const Member& mb = members[size_t(c.m)];
    const Vec3 ip = c.local * mb.inv_dx;
    float g[3];
    const double d = trilinear(accessors[size_t(c.m)], ip.x(), ip.y(), ip.z(), g);
    if (d < best.distance) {
      best.distance = d;
      best.which = c.m;
      // Rigid placement: rotate the local gradient back to the world.
      best.gradient = mb.local_from_world.linear().transpose() * (Vec3(g[0], g[1], g[2]) * mb.inv_dx);
    }
  }
  return best;
}

std::vector<Accessor> make_accessors(const std::vector<Placed>& placed) {
  std::vector<Accessor> acc;
  acc.reserve(placed.size());
  for (const auto& p : placed) acc.emplace_back(p.level_set.impl().grid->constTree());
  return acc;
}

std::vector<Member> members_of(const std::vector<Placed>& placed) {
  std::vector<Member> out;
  for (const auto& p : placed)
    out.push_back({p.world_from_local.inverse(), 1.0 / p.level_set.voxel_size(),
                   p.level_set.surface_bounds()});
  return out;
}

}  // namespace

UnionQuery::UnionQuery(std::vector<Placed> placed) : placed_(std::move(placed)) {
  far_ = 1e30;
  for (const auto& p : placed_) {
    check(p.level_set.valid(), "union query: a muscle has no level set");
    far_ = std::min(far_, p.level_set.exterior_width());
  }
  if (placed_.empty()) far_ = 1.0;
  std::vector<Iso3> xf;
  for (const auto& p : placed_) xf.push_back(p.world_from_local);
  set_transforms(xf);
}

void UnionQuery::set_transforms(const std::vector<Iso3>& world_from_local) {
  check(world_from_local.size() == placed_.size(), "union query: transform count mismatch");
  world_boxes_.clear();
  for (size_t i = 0; i < placed_.size(); ++i) {
    placed_[i].world_from_local = world_from_local[i];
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

UnionSample UnionQuery::query(const Vec3& world) const {
  auto acc = make_accessors(placed_);
  std::vector<Candidate> cand;
  return sample(world, members_of(placed_), world_boxes_, acc, cand, far_);
}

void UnionQuery::query(const Positions& world, VecX& distance, Positions& gradient,
                       VecXi& which) const {
  const long n = world.rows();
  distance.resize(n);
  gradient.resize(n, 3);
  which.resize(n);
  const auto members = members_of(placed_);
  tbb::parallel_for(tbb::blocked_range<long>(0, n, 2048), [&](const tbb::blocked_range<long>& r) {
    auto acc = make_accessors(placed_);
    std::vector<Candidate> cand;
    cand.reserve(placed_.size());
    for (long i = r.begin(); i < r.end(); ++i) {
      const UnionSample s = sample(world.row(i).transpose(), members, world_boxes_, acc, cand, far_);
      distance[i] = s.distance;
      gradient.row(i) = s.gradient.transpose();
      which[i] = s.which;
    }
  });
}

void UnionQuery::near(const Vec3& p, double threshold, std::vector<UnionSample>& out) const {
  out.clear();
  for (size_t m = 0; m < placed_.size(); ++m) {
    if (!world_boxes_[m].contains(p)) continue;
    const Iso3 local_from_world = placed_[m].world_from_local.inverse();
    const double inv_dx = 1.0 / placed_[m].level_set.voxel_size();
    const Vec3 ip = (local_from_world * p) * inv_dx;
    Accessor acc(placed_[m].level_set.impl().grid->constTree());
    float g[3];
    const double d = trilinear(acc, ip.x(), ip.y(), ip.z(), g);
    if (d >= threshold) continue;
    UnionSample s;
    s.distance = d;
    s.which = int(m);
    s.gradient = local_from_world.linear().transpose() * (Vec3(g[0], g[1], g[2]) * inv_dx);
    out.push_back(s);
  }
}

void UnionQuery::distance(const Positions& world, VecX& distance) const {
  Positions g;
  VecXi w;
  query(world, distance, g, w);
}

}  // namespace leman::implicit
