// Union queries over placed level sets: min of the members' signed distances, trilinear
// value + gradient from the 8 corners read through each level set's block table.
#include "implicit/union_query.h"

#if defined(__x86_64__)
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

LEMAN_INLINE const BlockTable& table_of(const Member& mb) {
  return *static_cast<const BlockTable*>(mb.table);
}

// Row r of a row-major map applied to (x, y, z), in the one order every kernel uses.
LEMAN_INLINE double apply_row(const double* r, double x, double y, double z) {
  return (r[0] * x + r[1] * y) + r[2] * z;
}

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
  const double* T = mb.index_from_world;
  BlockTable::Stencil s;
  if (!table_of(mb).find(apply_row(T, p.x(), p.y(), p.z()) + T[3],
                         apply_row(T + 4, p.x(), p.y(), p.z()) + T[7],
                         apply_row(T + 8, p.x(), p.y(), p.z()) + T[11], s))
    return false;  // only background there, never below the union's far distance
  // The block's bound, scaled by the least (positive values) or the most (negative ones) the
  // placement stretches.
  double lb = s.entry->lower[s.sub];
  if (!mb.rigid) lb = lb >= 0 ? lb * mb.stretch_min : lb * mb.stretch_max;
  if (lb >= threshold) return false;
  c = {lb, m, s.u, s.v, s.w, s.corner};
  return true;
}

// Signed distance (world units) and world gradient of a candidate's member.
LEMAN_INLINE double evaluate(const Member& mb, const Candidate& c, Vec3& gradient) {
  float g[3];
  double d = trilinear_at(c.corner, c.u, c.v, c.w, g);
  const double gx = g[0], gy = g[1], gz = g[2];
  const double* W = mb.gradient_to_world;
  double wx = apply_row(W, gx, gy, gz), wy = apply_row(W + 3, gx, gy, gz), wz = apply_row(W + 6, gx, gy, gz);
  if (!mb.rigid) {
    // First-order distance under the stretch; the gradient keeps the local one's length.
    const double gln = std::sqrt((gx * gx + gy * gy) + gz * gz) * mb.inv_dx;
    const double gwn = std::sqrt((wx * wx + wy * wy) + wz * wz);
    if (gwn > 1e-12) {
      const double r = gln / gwn;
      d *= r;
      wx *= r;
      wy *= r;
      wz *= r;
    }
  }
  gradient = Vec3(wx, wy, wz);
  return d;
}

// Whether (d, m) beats the best so far: the least distance, ties to the lowest muscle index.
// The union is then the least (distance, index) over the members in any order of visiting.
LEMAN_INLINE bool better(double d, int m, const UnionSample& best) {
  return d < best.distance || (d == best.distance && m < best.which);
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

// One point at a time, for single and batch queries alike. Muscles are visited lowest bound
// first, and a muscle whose lower bound is above the best distance so far is never sampled (its
// distance cannot be smaller).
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
    if (c.bound > best.distance) break;  // equal may still tie, and win on its index
    Vec3 gw;
    const double d = evaluate(members[size_t(c.m)], c, gw);
    if (better(d, c.m, best)) {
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

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define LEMAN_HAVE_WIDE 1
// The four-wide kernel: the scalar kernel's arithmetic, operation for operation, on four points
// at once (doubles in 256-bit lanes, floats and indices in 128-bit ones), so its results are the
// same bit for bit. No multiply-add is contracted: AVX2 alone has none.
#define LEMAN_AVX2 __attribute__((target("avx2")))

// Lanes whose bit is set in `bits`, as 32-bit and 64-bit lane masks.
LEMAN_AVX2 LEMAN_INLINE __m128i mask32(int bits) {
  const __m128i bit = _mm_setr_epi32(1, 2, 4, 8);
  return _mm_cmpeq_epi32(_mm_and_si128(_mm_set1_epi32(bits), bit), bit);
}
LEMAN_AVX2 LEMAN_INLINE __m256d mask64(int bits) {
  const __m256i bit = _mm256_setr_epi64x(1, 2, 4, 8);
  return _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(_mm256_set1_epi64x(bits), bit), bit));
}
LEMAN_AVX2 LEMAN_INLINE __m256d apply_row4(const double* r, __m256d x, __m256d y, __m256d z) {
  return _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(_mm256_set1_pd(r[0]), x), _mm256_mul_pd(_mm256_set1_pd(r[1]), y)),
                       _mm256_mul_pd(_mm256_set1_pd(r[2]), z));
}
// Lanes where 0 <= b < n.
LEMAN_AVX2 LEMAN_INLINE __m128i in_range(__m128i b, unsigned n) {
  return _mm_and_si128(_mm_cmpgt_epi32(b, _mm_set1_epi32(-1)), _mm_cmpgt_epi32(_mm_set1_epi32(int(n)), b));
}
// Four floats from p at four indices. Loads one by one: on processors whose microcode guards
// against gather data sampling, a gather instruction costs five times as much.
LEMAN_AVX2 LEMAN_INLINE __m128 load4(const float* p, const int* index) {
  return _mm_setr_ps(p[index[0]], p[index[1]], p[index[2]], p[index[3]]);
}
LEMAN_AVX2 LEMAN_INLINE __m128 lerp4(__m128 a, __m128 b, __m128 t) {
  return _mm_add_ps(a, _mm_mul_ps(t, _mm_sub_ps(b, a)));
}

// One member's candidate lanes in a group of four points (Candidate, four at a time).
struct WideCandidate {
  __m128 u, v, w;
  alignas(16) int corner[4];  // index in the table's values of each lane's stencil's first corner
  int m;
  int lanes;       // bit l: lane l is a candidate
  int group;       // which group of four points
};

// candidate() for the lanes in `lanes`.
LEMAN_AVX2 LEMAN_INLINE bool wide_candidate(const Member& mb, int m, __m256d X, __m256d Y, __m256d Z,
                                            int lanes, __m256d far, WideCandidate& c) {
  const double* T = mb.index_from_world;
  const __m256d ix = _mm256_add_pd(apply_row4(T, X, Y, Z), _mm256_set1_pd(T[3]));
  const __m256d iy = _mm256_add_pd(apply_row4(T + 4, X, Y, Z), _mm256_set1_pd(T[7]));
  const __m256d iz = _mm256_add_pd(apply_row4(T + 8, X, Y, Z), _mm256_set1_pd(T[11]));
  const __m256d fx = _mm256_floor_pd(ix), fy = _mm256_floor_pd(iy), fz = _mm256_floor_pd(iz);
  const __m128i x = _mm256_cvttpd_epi32(fx), y = _mm256_cvttpd_epi32(fy), z = _mm256_cvttpd_epi32(fz);
  const BlockTable& t = table_of(mb);
  const __m128i bx = _mm_sub_epi32(_mm_srai_epi32(x, BlockTable::kLog), _mm_set1_epi32(t.origin(0)));
  const __m128i by = _mm_sub_epi32(_mm_srai_epi32(y, BlockTable::kLog), _mm_set1_epi32(t.origin(1)));
  const __m128i bz = _mm_sub_epi32(_mm_srai_epi32(z, BlockTable::kLog), _mm_set1_epi32(t.origin(2)));
  const __m128i inside = _mm_and_si128(in_range(bx, t.blocks(0)), _mm_and_si128(in_range(by, t.blocks(1)), in_range(bz, t.blocks(2))));
  lanes &= _mm_movemask_ps(_mm_castsi128_ps(inside));
  if (!lanes) return false;
  const __m128i e = _mm_add_epi32(
      _mm_mullo_epi32(_mm_add_epi32(_mm_mullo_epi32(bx, _mm_set1_epi32(int(t.blocks(1)))), by), _mm_set1_epi32(int(t.blocks(2)))), bz);
  const __m128i four = _mm_set1_epi32(4), seven = _mm_set1_epi32(7);
  const __m128i sub = _mm_or_si128(_mm_and_si128(x, four), _mm_or_si128(_mm_srli_epi32(_mm_and_si128(y, four), 1),
                                                                       _mm_srli_epi32(_mm_and_si128(z, four), 2)));
  // Lanes that are not candidates read entry 0 (which every table with a block has).
  alignas(16) int at[4], cell[4];
  const __m128i on = mask32(lanes);
  _mm_store_si128(reinterpret_cast<__m128i*>(at), _mm_and_si128(e, on));
  _mm_store_si128(reinterpret_cast<__m128i*>(cell), sub);
  const BlockTable::Entry* entries = t.entries();
  const BlockTable::Entry &e0 = entries[at[0]], &e1 = entries[at[1]], &e2 = entries[at[2]], &e3 = entries[at[3]];
  const __m128 lower = _mm_setr_ps(e0.lower[cell[0]], e1.lower[cell[1]], e2.lower[cell[2]], e3.lower[cell[3]]);
  const __m128i first = _mm_setr_epi32(int(e0.first), int(e1.first), int(e2.first), int(e3.first));
  __m256d lb = _mm256_cvtps_pd(lower);
  if (!mb.rigid) {
    const __m256d positive = _mm256_cmp_pd(lb, _mm256_setzero_pd(), _CMP_GE_OQ);
    lb = _mm256_blendv_pd(_mm256_mul_pd(lb, _mm256_set1_pd(mb.stretch_max)),
                          _mm256_mul_pd(lb, _mm256_set1_pd(mb.stretch_min)), positive);
  }
  lanes &= _mm256_movemask_pd(_mm256_cmp_pd(lb, far, _CMP_LT_OQ));
  if (!lanes) return false;
  // BlockTable::offset: ((x & 7) * 9 + (y & 7)) * 9 + (z & 7), times nine as 8 k + k.
  static_assert(BlockTable::kPad == 9, "offsets below multiply by nine");
  const __m128i ox = _mm_and_si128(x, seven);
  const __m128i oxy = _mm_add_epi32(_mm_add_epi32(_mm_slli_epi32(ox, 3), ox), _mm_and_si128(y, seven));
  const __m128i offset = _mm_add_epi32(_mm_add_epi32(_mm_slli_epi32(oxy, 3), oxy), _mm_and_si128(z, seven));
  c.u = _mm256_cvtpd_ps(_mm256_sub_pd(ix, fx));
  c.v = _mm256_cvtpd_ps(_mm256_sub_pd(iy, fy));
  c.w = _mm256_cvtpd_ps(_mm256_sub_pd(iz, fz));
  _mm_store_si128(reinterpret_cast<__m128i*>(c.corner), _mm_and_si128(_mm_add_epi32(first, offset), mask32(lanes)));
  // The stencils are sampled once the whole group's candidates are known: ask for their lines now.
  constexpr int kX = BlockTable::kPad * BlockTable::kPad, kY = BlockTable::kPad;
  for (int l = 0; l < 4; ++l) {
    const float* v = t.values() + c.corner[l];
    _mm_prefetch(reinterpret_cast<const char*>(v), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(v + kY + 1), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(v + kX), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(v + kX + kY + 1), _MM_HINT_T0);
  }
  c.m = m;
  c.lanes = lanes;
  return true;
}

// The best so far of four points (UnionSample, four at a time).
struct WideBest {
  __m256d distance, gx, gy, gz;
  __m128i which;
};

// evaluate() and the update of the best for every candidate lane. No lane is skipped for its
// bound: that would make each member's reads wait for the previous member's result, and the
// waits cost more than the samples they save.
LEMAN_AVX2 LEMAN_INLINE void wide_evaluate(const Member& mb, const WideCandidate& c, WideBest& best) {
  const int lanes = c.lanes;
  const float* d = table_of(mb).values();
  constexpr int X = BlockTable::kPad * BlockTable::kPad, Y = BlockTable::kPad;
  const __m128 s0 = load4(d, c.corner), s1 = load4(d + X, c.corner);
  const __m128 s2 = load4(d + Y, c.corner), s3 = load4(d + X + Y, c.corner);
  const __m128 s4 = load4(d + 1, c.corner), s5 = load4(d + X + 1, c.corner);
  const __m128 s6 = load4(d + Y + 1, c.corner), s7 = load4(d + X + Y + 1, c.corner);
  // trilinear_at(), operation for operation.
  const __m128 a00 = lerp4(s0, s1, c.u), a10 = lerp4(s2, s3, c.u);
  const __m128 a01 = lerp4(s4, s5, c.u), a11 = lerp4(s6, s7, c.u);
  const __m128 b0 = lerp4(a00, a10, c.v), b1 = lerp4(a01, a11, c.v);
  const __m128 d00 = _mm_sub_ps(s1, s0), d10 = _mm_sub_ps(s3, s2), d01 = _mm_sub_ps(s5, s4), d11 = _mm_sub_ps(s7, s6);
  const __m128 e0 = lerp4(d00, d10, c.v), e1 = lerp4(d01, d11, c.v);
  const __m128 g0 = lerp4(e0, e1, c.w);
  const __m128 h0 = _mm_sub_ps(a10, a00), h1 = _mm_sub_ps(a11, a01);
  const __m128 g1 = _mm_add_ps(h0, _mm_mul_ps(c.w, _mm_sub_ps(h1, h0)));
  const __m128 g2 = _mm_sub_ps(b1, b0);
  __m256d dist = _mm256_cvtps_pd(lerp4(b0, b1, c.w));
  const __m256d gx = _mm256_cvtps_pd(g0), gy = _mm256_cvtps_pd(g1), gz = _mm256_cvtps_pd(g2);
  const double* W = mb.gradient_to_world;
  __m256d wx = apply_row4(W, gx, gy, gz), wy = apply_row4(W + 3, gx, gy, gz), wz = apply_row4(W + 6, gx, gy, gz);
  if (!mb.rigid) {
    const __m256d gln = _mm256_mul_pd(
        _mm256_sqrt_pd(_mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(gx, gx), _mm256_mul_pd(gy, gy)), _mm256_mul_pd(gz, gz))),
        _mm256_set1_pd(mb.inv_dx));
    const __m256d gwn =
        _mm256_sqrt_pd(_mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(wx, wx), _mm256_mul_pd(wy, wy)), _mm256_mul_pd(wz, wz)));
    const __m256d r = _mm256_blendv_pd(_mm256_set1_pd(1.0), _mm256_div_pd(gln, gwn),
                                       _mm256_cmp_pd(gwn, _mm256_set1_pd(1e-12), _CMP_GT_OQ));
    dist = _mm256_mul_pd(dist, r);
    wx = _mm256_mul_pd(wx, r);
    wy = _mm256_mul_pd(wy, r);
    wz = _mm256_mul_pd(wz, r);
  }
  // better(), four at a time.
  const __m256d lower_index = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm_cmpgt_epi32(best.which, _mm_set1_epi32(c.m))));
  __m256d win = _mm256_or_pd(_mm256_cmp_pd(dist, best.distance, _CMP_LT_OQ),
                             _mm256_and_pd(_mm256_cmp_pd(dist, best.distance, _CMP_EQ_OQ), lower_index));
  win = _mm256_and_pd(win, mask64(lanes));
  best.distance = _mm256_blendv_pd(best.distance, dist, win);
  best.gx = _mm256_blendv_pd(best.gx, wx, win);
  best.gy = _mm256_blendv_pd(best.gy, wy, win);
  best.gz = _mm256_blendv_pd(best.gz, wz, win);
  best.which = _mm_blendv_epi8(best.which, _mm_set1_epi32(c.m), mask32(_mm256_movemask_pd(win)));
}

// Every pending candidate's lanes, into the best of its group.
LEMAN_AVX2 LEMAN_INLINE void wide_resolve(const std::vector<Member>& members, const WideCandidate* cand,
                                          int count, WideBest* best) {
  for (int j = 0; j < count; ++j) wide_evaluate(members[size_t(cand[j].m)], cand[j], best[cand[j].group]);
}

// sample_range() four points at a time, sixteen at once: for each group of four, the members
// whose boxes hold any of them and each one's candidate lanes; then every candidate sampled
// (and earlier whenever the pending candidates fill their slots).
// The candidates of different groups and members are independent, so their reads overlap. The
// result is the least (distance, index) of the samples, whatever order they come in.
LEMAN_AVX2 void sample_range_wide(const Positions& world, long begin, long end, const std::vector<Member>& members,
                                  const float* box_lanes, double far, VecX& distance, Positions& gradient,
                                  VecXi& which) {
  constexpr int kGroups = 4, kPending = 256;
  WideCandidate cand[kPending];
  const __m256d far4 = _mm256_set1_pd(far);
  for (long g0 = begin; g0 < end; g0 += 4 * kGroups) {
    const int groups = int(std::min<long>(kGroups, (end - g0 + 3) / 4));
    WideBest best[kGroups];
    int count = 0;
    for (int q = 0; q < groups; ++q) {
      const long i0 = g0 + 4 * q;
      const int n = int(std::min<long>(4, end - i0));
      alignas(32) double px[4], py[4], pz[4];
      for (int l = 0; l < 4; ++l) {  // a short group repeats its last point in the unused lanes
        const long i = i0 + std::min(l, n - 1);
        px[l] = world(i, 0);
        py[l] = world(i, 1);
        pz[l] = world(i, 2);
      }
      const __m256d X = _mm256_load_pd(px), Y = _mm256_load_pd(py), Z = _mm256_load_pd(pz);
      best[q] = {far4, _mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd(), _mm_set1_epi32(-1)};
      // Each member's box against the four points at once (the same single-precision test as
      // boxes_holding).
      const __m128 fx = _mm256_cvtpd_ps(X), fy = _mm256_cvtpd_ps(Y), fz = _mm256_cvtpd_ps(Z);
      const int live = (1 << n) - 1;
      for (size_t m = 0; m < members.size(); ++m) {
        const float* b = box_lanes + m / 4 * 24 + m % 4;
        __m128 in = _mm_and_ps(_mm_cmpge_ps(fx, _mm_set1_ps(b[0])), _mm_cmple_ps(fx, _mm_set1_ps(b[4])));
        in = _mm_and_ps(in, _mm_and_ps(_mm_cmpge_ps(fy, _mm_set1_ps(b[8])), _mm_cmple_ps(fy, _mm_set1_ps(b[12]))));
        in = _mm_and_ps(in, _mm_and_ps(_mm_cmpge_ps(fz, _mm_set1_ps(b[16])), _mm_cmple_ps(fz, _mm_set1_ps(b[20]))));
        const int lanes = _mm_movemask_ps(in) & live;
        if (!lanes) continue;
        if (count == kPending) {
          wide_resolve(members, cand, count, best);
          count = 0;
        }
        if (wide_candidate(members[m], int(m), X, Y, Z, lanes, far4, cand[count])) cand[count++].group = q;
      }
    }
    wide_resolve(members, cand, count, best);
    for (int q = 0; q < groups; ++q) {
      const long i0 = g0 + 4 * q;
      const int n = int(std::min<long>(4, end - i0));
      alignas(32) double d[4], gx[4], gy[4], gz[4];
      alignas(16) int w[4];
      _mm256_store_pd(d, best[q].distance);
      _mm256_store_pd(gx, best[q].gx);
      _mm256_store_pd(gy, best[q].gy);
      _mm256_store_pd(gz, best[q].gz);
      _mm_store_si128(reinterpret_cast<__m128i*>(w), best[q].which);
      for (int l = 0; l < n; ++l) {
        distance[i0 + l] = d[l];
        gradient(i0 + l, 0) = gx[l];
        gradient(i0 + l, 1) = gy[l];
        gradient(i0 + l, 2) = gz[l];
        which[i0 + l] = w[l];
      }
    }
  }
}

bool processor_has_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}
#else
bool processor_has_avx2() { return false; }
#endif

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
    const Aff3 index_from_world = Eigen::Scaling(mb.inv_dx) * local_from_world;
    const Mat3 gradient_to_world = local_from_world.linear().transpose() * mb.inv_dx;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        mb.index_from_world[4 * r + c] = index_from_world.linear()(r, c);
        mb.gradient_to_world[3 * r + c] = gradient_to_world(r, c);
      }
      mb.index_from_world[4 * r + 3] = index_from_world.translation()[r];
    }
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

bool UnionQuery::wide() const { return wide_requested_ && processor_has_avx2(); }

// The kernel over points [begin, end) of `world`, for batch and single queries alike.
void UnionQuery::sample_rows(const Positions& world, long begin, long end, VecX& distance,
                             Positions& gradient, VecXi& which) const {
#if defined(LEMAN_HAVE_WIDE)
  if (wide()) {
    sample_range_wide(world, begin, end, members_, box_lanes_.data(), far_, distance, gradient, which);
    return;
  }
#endif
  CandidateSlots cand(members_.size());
  sample_range(world, begin, end, members_, box_lanes_.data(), far_, cand.data(), distance, gradient,
               which);
}

UnionSample UnionQuery::query(const Vec3& world) const {
  const Positions p = world.transpose();
  VecX d(1);
  Positions g(1, 3);
  VecXi w(1);
  sample_rows(p, 0, 1, d, g, w);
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
  tbb::parallel_for(tbb::blocked_range<long>(0, count, 256), [&](const tbb::blocked_range<long>& r) {
    sample_rows(world, r.begin(), r.end(), distance, gradient, which);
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
