// Union queries over placed level sets: min of the members' signed distances, trilinear
// value + gradient from the 8 corners read through each level set's block table. The one-point
// and the eight-wide (AVX2) kernels stay in this one file, side by side, because they must give
// bit-identical results and are changed together.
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

// Row r of a row-major map applied to (x, y, z), in the one order every kernel uses. Both
// kernels compute in single precision (the stored distances are floats): the wide one then
// resolves eight points per instruction.
LEMAN_INLINE float apply_row(const float* r, float x, float y, float z) {
  return (r[0] * x + r[1] * y) + r[2] * z;
}

// A member that may be the nearest at a point: its lower bound there and the stencil to sample.
struct Candidate {
  float bound;
  int m;
  float u, v, w;         // the point's fractions in its stencil
  const float* corner;   // the stencil's first value in its block
};

// The member's candidate at world point p, or false when its lower bound there is not below
// `threshold` (then its distance cannot be).
LEMAN_INLINE bool candidate(const Member& mb, int m, const Vec3& p, double threshold, Candidate& c) {
  const float* T = mb.index_from_world;
  const float x = float(p.x()), y = float(p.y()), z = float(p.z());
  BlockTable::Stencil s;
  // (The table floors and subtracts in double: exact for these floats, as in single precision.)
  if (!table_of(mb).find(apply_row(T, x, y, z) + T[3], apply_row(T + 4, x, y, z) + T[7],
                         apply_row(T + 8, x, y, z) + T[11], s))
    return false;  // only background there, never below the union's far distance
  // The block's bound, scaled by the least (positive values) or the most (negative ones) the
  // placement stretches.
  float lb = s.entry->lower[s.sub];
  if (!mb.rigid) lb = lb >= 0 ? lb * mb.stretch_min : lb * mb.stretch_max;
  if (lb >= threshold) return false;
  c = {lb, m, s.u, s.v, s.w, s.corner};
  return true;
}

// Signed distance (world units) and world gradient of a candidate's member.
LEMAN_INLINE float evaluate(const Member& mb, const Candidate& c, Vec3& gradient) {
  float g[3];
  float d = trilinear_at(c.corner, c.u, c.v, c.w, g);
  const float gx = g[0], gy = g[1], gz = g[2];
  const float* W = mb.gradient_to_world;
  float wx = apply_row(W, gx, gy, gz), wy = apply_row(W + 3, gx, gy, gz), wz = apply_row(W + 6, gx, gy, gz);
  if (!mb.rigid) {
    // First-order distance under the stretch; the gradient keeps the local one's length.
    const float gln = std::sqrt((gx * gx + gy * gy) + gz * gz) * mb.inv_dx;
    const float gwn = std::sqrt((wx * wx + wy * wy) + wz * wz);
    if (gwn > 1e-12f) {
      const float r = gln / gwn;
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
LEMAN_INLINE bool better(float d, int m, const UnionSample& best) {
  return d < best.distance || (d == best.distance && m < best.which);
}

#if defined(__SSE2__)
// Bit m of the result is set when the world box of member base + m meets the box from
// (x0, y0, z0) to (x1, y1, z1) (each the same in all four lanes), for up to 64 members from
// `base`, four boxes per comparison (UnionQuery::box_lanes_ layout). No bound may be NaN.
LEMAN_INLINE uint64_t boxes_meeting(__m128 x0, __m128 x1, __m128 y0, __m128 y1, __m128 z0, __m128 z1,
                                    const float* lanes, size_t members, size_t base) {
  const size_t count = std::min<size_t>(64, members - base), groups = (count + 3) / 4;
  const float* g = lanes + base / 4 * 24;
  uint64_t mask = 0;
  for (size_t k = 0; k < groups; ++k, g += 24) {
    __m128 in = _mm_and_ps(_mm_cmpge_ps(x1, _mm_loadu_ps(g)), _mm_cmple_ps(x0, _mm_loadu_ps(g + 4)));
    in = _mm_and_ps(in, _mm_and_ps(_mm_cmpge_ps(y1, _mm_loadu_ps(g + 8)), _mm_cmple_ps(y0, _mm_loadu_ps(g + 12))));
    in = _mm_and_ps(in, _mm_and_ps(_mm_cmpge_ps(z1, _mm_loadu_ps(g + 16)), _mm_cmple_ps(z0, _mm_loadu_ps(g + 20))));
    mask |= uint64_t(unsigned(_mm_movemask_ps(in))) << (4 * k);
  }
  return count == 64 ? mask : mask & ((uint64_t(1) << count) - 1);  // not the empty slots past the last
}
#endif

// Bit m of the result is set when the world box of member base + m holds p, for up to 64
// members from `base`. The boxes are in single precision: rounding is monotonic, so a point
// inside a box stays inside it. (A NaN coordinate is in no box.)
LEMAN_INLINE uint64_t boxes_holding(const Vec3& p, const float* lanes, size_t members, size_t base) {
#if defined(__SSE2__)
  const __m128 x = _mm_set1_ps(float(p.x())), y = _mm_set1_ps(float(p.y())), z = _mm_set1_ps(float(p.z()));
  return boxes_meeting(x, x, y, y, z, z, lanes, members, base);
#else
  const size_t groups = (std::min<size_t>(64, members - base) + 3) / 4;
  const float* g = lanes + base / 4 * 24;
  uint64_t mask = 0;
  const float x = float(p.x()), y = float(p.y()), z = float(p.z());
  for (size_t k = 0; k < groups; ++k, g += 24)
    for (int l = 0; l < 4; ++l) {
      const bool in = (x >= g[l]) & (x <= g[4 + l]) & (y >= g[8 + l]) & (y <= g[12 + l]) &
                      (z >= g[16 + l]) & (z <= g[20 + l]);
      mask |= uint64_t(in) << (4 * k + size_t(l));
    }
  return mask;
#endif
}

// The two nearest members' distances (a <= b) blended where they are within `k` of each other
// (polynomial smooth minimum; Quilez): smin = b + h (a - b) - k h (1 - h) with
// h = 1/2 + (b - a) / (2k), and its gradient h g_a + (1 - h) g_b. Equal to the least distance
// where the two are k or more apart; below both where they are closer, with a gradient that
// turns smoothly from one member's to the other's across a crease. In single precision, in the
// order the eight-wide kernel computes it.
LEMAN_INLINE void smooth_union(UnionSample& best, const UnionSample& second, float k) {
  if (second.which < 0) return;
  const float a = float(best.distance), b = float(second.distance);
  const float diff = b - a;
  if (!(diff < k)) return;
  const float h = 0.5f + 0.5f * (diff / k);
  const float one_h = 1.0f - h;
  best.distance = (b + h * (a - b)) - (k * h) * one_h;
  const Eigen::Vector3f ga = best.gradient.cast<float>(), gb = second.gradient.cast<float>();
  best.gradient = Vec3(h * ga.x() + one_h * gb.x(), h * ga.y() + one_h * gb.y(), h * ga.z() + one_h * gb.z());
}

// One point at a time, for single and batch queries alike. Muscles are visited lowest bound
// first, and a muscle whose lower bound is above the best distance so far is never sampled (its
// distance cannot be smaller).
LEMAN_INLINE UnionSample sample(const Vec3& p, const std::vector<Member>& members,
                                const float* box_lanes, Candidate* cand, double far, float blend) {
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
  UnionSample best, second;
  best.distance = second.distance = far;
  for (size_t i = 0; i < count; ++i) {
    const Candidate& c = cand[i];
    // Equal may still tie, and win on its index. With a blend, a member within `blend` of the
    // best may still be the second (and one farther cannot change the blend).
    if (c.bound > float(best.distance) + blend) break;
    Vec3 gw;
    const float d = evaluate(members[size_t(c.m)], c, gw);
    if (better(d, c.m, best)) {
      second = best;
      best.distance = d;
      best.which = c.m;
      best.gradient = gw;
    } else if (blend > 0 && better(d, c.m, second)) {
      second.distance = d;
      second.which = c.m;
      second.gradient = gw;
    }
  }
  if (blend > 0) smooth_union(best, second, blend);
  return best;
}

// The batch kernel over points [begin, end) of `world`, for batch and single queries alike.
LEMAN_WIDE void sample_range(const Positions& world, long begin, long end, const std::vector<Member>& members,
                             const float* box_lanes, double far, float blend, Candidate* cand,
                             VecX& distance, Positions& gradient, VecXi& which) {
  for (long i = begin; i < end; ++i) {
    const UnionSample s = sample(world.row(i).transpose(), members, box_lanes, cand, far, blend);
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
// The eight-wide kernel: the scalar kernel's arithmetic, operation for operation, on eight points
// at once (single precision and 32-bit indices in 256-bit lanes), so its results are the same
// bit for bit. No multiply-add is contracted: AVX2 alone has none.
#define LEMAN_AVX2 __attribute__((target("avx2")))

// Lanes whose bit is set in `bits`, as 32-bit lane masks.
LEMAN_AVX2 LEMAN_INLINE __m256i mask8(int bits) {
  const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
  return _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(bits), bit), bit);
}
LEMAN_AVX2 LEMAN_INLINE __m256 apply_row8(const float* r, __m256 x, __m256 y, __m256 z) {
  return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(r[0]), x), _mm256_mul_ps(_mm256_set1_ps(r[1]), y)),
                       _mm256_mul_ps(_mm256_set1_ps(r[2]), z));
}
LEMAN_AVX2 LEMAN_INLINE __m256 norm8(__m256 x, __m256 y, __m256 z) {
  return _mm256_sqrt_ps(_mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(x, x), _mm256_mul_ps(y, y)), _mm256_mul_ps(z, z)));
}
// Lanes where 0 <= b < n.
LEMAN_AVX2 LEMAN_INLINE __m256i in_range(__m256i b, unsigned n) {
  return _mm256_and_si256(_mm256_cmpgt_epi32(b, _mm256_set1_epi32(-1)), _mm256_cmpgt_epi32(_mm256_set1_epi32(int(n)), b));
}
// Four floats from a and four from b, in the low and the high half.
LEMAN_AVX2 LEMAN_INLINE __m256 load2x4(const float* a, const float* b) {
  return _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(a)), _mm_loadu_ps(b), 1);
}
// The eight corners of each of eight lanes' stencils (eight consecutive floats from p + i[l]),
// transposed into eight vectors: corner k of lane l in lane l of s[k]. By 128-bit loads, not a
// gather: on processors whose microcode guards against gather data sampling, a gather
// instruction costs five times as much.
LEMAN_AVX2 LEMAN_INLINE void load8_stencils(const float* p, const int* i, __m256* s) {
  for (int o = 0; o < 8; o += 4) {  // corners 0-3 (layer z), then 4-7 (layer z + 1)
    // Lane l's corners in the low half of t[l], lane l + 4's in the high half.
    const __m256 t0 = load2x4(p + i[0] + o, p + i[4] + o), t1 = load2x4(p + i[1] + o, p + i[5] + o);
    const __m256 t2 = load2x4(p + i[2] + o, p + i[6] + o), t3 = load2x4(p + i[3] + o, p + i[7] + o);
    const __m256 u0 = _mm256_unpacklo_ps(t0, t1), u1 = _mm256_unpackhi_ps(t0, t1);
    const __m256 u2 = _mm256_unpacklo_ps(t2, t3), u3 = _mm256_unpackhi_ps(t2, t3);
    s[o] = _mm256_shuffle_ps(u0, u2, _MM_SHUFFLE(1, 0, 1, 0));
    s[o + 1] = _mm256_shuffle_ps(u0, u2, _MM_SHUFFLE(3, 2, 3, 2));
    s[o + 2] = _mm256_shuffle_ps(u1, u3, _MM_SHUFFLE(1, 0, 1, 0));
    s[o + 3] = _mm256_shuffle_ps(u1, u3, _MM_SHUFFLE(3, 2, 3, 2));
  }
}
LEMAN_AVX2 LEMAN_INLINE __m256 lerp8(__m256 a, __m256 b, __m256 t) {
  return _mm256_add_ps(a, _mm256_mul_ps(t, _mm256_sub_ps(b, a)));
}

// Eight consecutive rows (x, y, z) of a row-major matrix of doubles, in single precision, as
// three vectors: six loads, six conversions, and blends and in-lane permutes that sort each
// half's x0 y0 z0 x1 | y1 z1 x2 y2 | z2 x3 y3 z3 into x, y and z.
LEMAN_AVX2 LEMAN_INLINE __m128 load4_as_float(const double* a) { return _mm256_cvtpd_ps(_mm256_loadu_pd(a)); }
LEMAN_AVX2 LEMAN_INLINE void load8_points(const double* p, __m256& X, __m256& Y, __m256& Z) {
  static_assert(Positions::IsRowMajor && Positions::ColsAtCompileTime == 3, "rows of three doubles");
  static_assert(sizeof(VecXi::Scalar) == 4, "32-bit muscle indices");
  const __m256 m0 = _mm256_insertf128_ps(_mm256_castps128_ps256(load4_as_float(p)), load4_as_float(p + 12), 1);
  const __m256 m1 = _mm256_insertf128_ps(_mm256_castps128_ps256(load4_as_float(p + 4)), load4_as_float(p + 16), 1);
  const __m256 m2 = _mm256_insertf128_ps(_mm256_castps128_ps256(load4_as_float(p + 8)), load4_as_float(p + 20), 1);
  X = _mm256_permute_ps(_mm256_blend_ps(_mm256_blend_ps(m0, m1, 0x44), m2, 0x22), _MM_SHUFFLE(1, 2, 3, 0));
  Y = _mm256_permute_ps(_mm256_blend_ps(_mm256_blend_ps(m0, m1, 0x99), m2, 0x44), _MM_SHUFFLE(2, 3, 0, 1));
  Z = _mm256_permute_ps(_mm256_blend_ps(_mm256_blend_ps(m0, m1, 0x22), m2, 0x99), _MM_SHUFFLE(3, 0, 1, 2));
}
// The reverse: eight rows (X[l], Y[l], Z[l]) written as doubles from p.
LEMAN_AVX2 LEMAN_INLINE void store8_points(double* p, __m256 X, __m256 Y, __m256 Z) {
  const __m256 m0 = _mm256_blend_ps(_mm256_blend_ps(_mm256_permute_ps(X, _MM_SHUFFLE(1, 0, 0, 0)),
                                                    _mm256_permute_ps(Y, _MM_SHUFFLE(0, 0, 0, 0)), 0x22),
                                    _mm256_permute_ps(Z, _MM_SHUFFLE(0, 0, 0, 0)), 0x44);
  const __m256 m1 = _mm256_blend_ps(_mm256_blend_ps(_mm256_permute_ps(Y, _MM_SHUFFLE(2, 1, 1, 1)),
                                                    _mm256_permute_ps(Z, _MM_SHUFFLE(1, 1, 1, 1)), 0x22),
                                    _mm256_permute_ps(X, _MM_SHUFFLE(2, 2, 2, 2)), 0x44);
  const __m256 m2 = _mm256_blend_ps(_mm256_blend_ps(_mm256_permute_ps(Z, _MM_SHUFFLE(3, 2, 2, 2)),
                                                    _mm256_permute_ps(X, _MM_SHUFFLE(3, 3, 3, 3)), 0x22),
                                    _mm256_permute_ps(Y, _MM_SHUFFLE(3, 3, 3, 3)), 0x44);
  _mm256_storeu_pd(p, _mm256_cvtps_pd(_mm256_castps256_ps128(m0)));
  _mm256_storeu_pd(p + 4, _mm256_cvtps_pd(_mm256_castps256_ps128(m1)));
  _mm256_storeu_pd(p + 8, _mm256_cvtps_pd(_mm256_castps256_ps128(m2)));
  _mm256_storeu_pd(p + 12, _mm256_cvtps_pd(_mm256_extractf128_ps(m0, 1)));
  _mm256_storeu_pd(p + 16, _mm256_cvtps_pd(_mm256_extractf128_ps(m1, 1)));
  _mm256_storeu_pd(p + 20, _mm256_cvtps_pd(_mm256_extractf128_ps(m2, 1)));
}

// The least and the greatest of eight lanes, in every lane of a four-lane vector.
LEMAN_AVX2 LEMAN_INLINE __m128 least8(__m256 v) {
  __m128 r = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  r = _mm_min_ps(r, _mm_movehl_ps(r, r));
  r = _mm_min_ps(r, _mm_shuffle_ps(r, r, _MM_SHUFFLE(1, 1, 1, 1)));
  return _mm_shuffle_ps(r, r, 0);
}
LEMAN_AVX2 LEMAN_INLINE __m128 greatest8(__m256 v) {
  __m128 r = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  r = _mm_max_ps(r, _mm_movehl_ps(r, r));
  r = _mm_max_ps(r, _mm_shuffle_ps(r, r, _MM_SHUFFLE(1, 1, 1, 1)));
  return _mm_shuffle_ps(r, r, 0);
}
// Bit m of the result is set when the world box of member base + m meets the box of eight
// points (X, Y, Z), for up to 64 members from `base`. Only a member whose box meets theirs can
// hold one of the points. The points must not be NaN.
LEMAN_AVX2 LEMAN_INLINE uint64_t boxes_meeting(__m256 X, __m256 Y, __m256 Z, const float* lanes, size_t members,
                                               size_t base) {
  return boxes_meeting(least8(X), greatest8(X), least8(Y), greatest8(Y), least8(Z), greatest8(Z), lanes, members,
                       base);
}

// One member's candidate lanes in a group of eight points (Candidate, eight at a time).
struct WideCandidate {
  __m256 u, v, w;
  alignas(32) int corner[8];  // index in the table's values of each lane's stencil's first corner
  int m;
  int lanes;  // bit l: lane l is a candidate
  int group;  // which group of eight points
};

// candidate() for the lanes in `lanes`; `far` is the threshold.
LEMAN_AVX2 LEMAN_INLINE bool wide_candidate(const Member& mb, int m, __m256 X, __m256 Y, __m256 Z,
                                            int lanes, __m256 far, WideCandidate& c) {
  const float* T = mb.index_from_world;
  const __m256 ix = _mm256_add_ps(apply_row8(T, X, Y, Z), _mm256_set1_ps(T[3]));
  const __m256 iy = _mm256_add_ps(apply_row8(T + 4, X, Y, Z), _mm256_set1_ps(T[7]));
  const __m256 iz = _mm256_add_ps(apply_row8(T + 8, X, Y, Z), _mm256_set1_ps(T[11]));
  const __m256 fx = _mm256_floor_ps(ix), fy = _mm256_floor_ps(iy), fz = _mm256_floor_ps(iz);
  const __m256i x = _mm256_cvttps_epi32(fx), y = _mm256_cvttps_epi32(fy), z = _mm256_cvttps_epi32(fz);
  const BlockTable& t = table_of(mb);
  const __m256i bx = _mm256_sub_epi32(_mm256_srai_epi32(x, BlockTable::kLog), _mm256_set1_epi32(t.origin(0)));
  const __m256i by = _mm256_sub_epi32(_mm256_srai_epi32(y, BlockTable::kLog), _mm256_set1_epi32(t.origin(1)));
  const __m256i bz = _mm256_sub_epi32(_mm256_srai_epi32(z, BlockTable::kLog), _mm256_set1_epi32(t.origin(2)));
  const __m256i inside =
      _mm256_and_si256(in_range(bx, t.blocks(0)), _mm256_and_si256(in_range(by, t.blocks(1)), in_range(bz, t.blocks(2))));
  lanes &= _mm256_movemask_ps(_mm256_castsi256_ps(inside));
  if (!lanes) return false;
  const __m256i e = _mm256_add_epi32(
      _mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(bx, _mm256_set1_epi32(int(t.blocks(1)))), by),
                         _mm256_set1_epi32(int(t.blocks(2)))),
      bz);
  const __m256i four = _mm256_set1_epi32(4), seven = _mm256_set1_epi32(7);
  const __m256i sub = _mm256_or_si256(_mm256_and_si256(x, four),
                                      _mm256_or_si256(_mm256_srli_epi32(_mm256_and_si256(y, four), 1),
                                                      _mm256_srli_epi32(_mm256_and_si256(z, four), 2)));
  // Lanes that are not candidates read entry 0 (which every table with a block has).
  alignas(32) int at[8], cell[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(at), _mm256_and_si256(e, mask8(lanes)));
  _mm256_store_si256(reinterpret_cast<__m256i*>(cell), sub);
  const BlockTable::Entry* entries = t.entries();
  alignas(32) float lower[8];
  alignas(32) int first[8];
  for (int l = 0; l < 8; ++l) {
    const BlockTable::Entry& en = entries[at[l]];
    lower[l] = en.lower[cell[l]];
    first[l] = int(en.first);
  }
  __m256 lb = _mm256_load_ps(lower);
  if (!mb.rigid) {
    const __m256 positive = _mm256_cmp_ps(lb, _mm256_setzero_ps(), _CMP_GE_OQ);
    lb = _mm256_blendv_ps(_mm256_mul_ps(lb, _mm256_set1_ps(mb.stretch_max)),
                          _mm256_mul_ps(lb, _mm256_set1_ps(mb.stretch_min)), positive);
  }
  lanes &= _mm256_movemask_ps(_mm256_cmp_ps(lb, far, _CMP_LT_OQ));
  if (!lanes) return false;
  // BlockTable::offset: ((x & 7) * 8 + (y & 7)) * 36 + 4 * (z & 7), times 36 as 32 k + 4 k.
  static_assert(BlockTable::kDim == 8 && BlockTable::kColumn == 36, "offsets below multiply by 8 and 36");
  const __m256i oxy = _mm256_add_epi32(_mm256_slli_epi32(_mm256_and_si256(x, seven), 3), _mm256_and_si256(y, seven));
  const __m256i offset = _mm256_add_epi32(_mm256_add_epi32(_mm256_slli_epi32(oxy, 5), _mm256_slli_epi32(oxy, 2)),
                                          _mm256_slli_epi32(_mm256_and_si256(z, seven), 2));
  c.u = _mm256_sub_ps(ix, fx);
  c.v = _mm256_sub_ps(iy, fy);
  c.w = _mm256_sub_ps(iz, fz);
  _mm256_store_si256(reinterpret_cast<__m256i*>(c.corner),
                     _mm256_and_si256(_mm256_add_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(first)), offset),
                                      mask8(lanes)));
  // The stencils are sampled once the whole group's candidates are known: ask for their first
  // lines now (a stencil lies in one line three times in four). Every lane, so no branch waits
  // on which lanes are candidates; the others ask for the table's first line.
  for (int l = 0; l < 8; ++l) {
    const float* v = t.values() + c.corner[l];
    _mm_prefetch(reinterpret_cast<const char*>(v), _MM_HINT_T0);
  }
  c.m = m;
  c.lanes = lanes;
  return true;
}

// The best so far of eight points (UnionSample, eight at a time), and the second best for a
// blended union.
struct WideBest {
  __m256 distance, gx, gy, gz;
  __m256i which;
  __m256 distance2, gx2, gy2, gz2;
  __m256i which2;
};

// Lanes where (dist, member) beats (d, w): better(), eight at a time.
LEMAN_AVX2 LEMAN_INLINE __m256 beats8(__m256 dist, __m256i member, __m256 d, __m256i w) {
  const __m256 lower_index = _mm256_castsi256_ps(_mm256_cmpgt_epi32(w, member));
  return _mm256_or_ps(_mm256_cmp_ps(dist, d, _CMP_LT_OQ), _mm256_and_ps(_mm256_cmp_ps(dist, d, _CMP_EQ_OQ), lower_index));
}

// evaluate() and the update of the best for every candidate lane. No lane is skipped for its
// bound: that would make each member's reads wait for the previous member's result, and the
// waits cost more than the samples they save.
template <bool kBlend>
LEMAN_AVX2 LEMAN_INLINE void wide_evaluate(const Member& mb, const WideCandidate& c, WideBest& best) {
  const float* d = table_of(mb).values();
  __m256 s[8];  // the stencil's corners, in trilinear_at()'s order
  load8_stencils(d, c.corner, s);
  const __m256 s0 = s[0], s1 = s[1], s2 = s[2], s3 = s[3], s4 = s[4], s5 = s[5], s6 = s[6], s7 = s[7];
  // trilinear_at(), operation for operation.
  const __m256 a00 = lerp8(s0, s1, c.u), a10 = lerp8(s2, s3, c.u);
  const __m256 a01 = lerp8(s4, s5, c.u), a11 = lerp8(s6, s7, c.u);
  const __m256 b0 = lerp8(a00, a10, c.v), b1 = lerp8(a01, a11, c.v);
  const __m256 d00 = _mm256_sub_ps(s1, s0), d10 = _mm256_sub_ps(s3, s2);
  const __m256 d01 = _mm256_sub_ps(s5, s4), d11 = _mm256_sub_ps(s7, s6);
  const __m256 e0 = lerp8(d00, d10, c.v), e1 = lerp8(d01, d11, c.v);
  const __m256 gx = lerp8(e0, e1, c.w);
  const __m256 h0 = _mm256_sub_ps(a10, a00), h1 = _mm256_sub_ps(a11, a01);
  const __m256 gy = _mm256_add_ps(h0, _mm256_mul_ps(c.w, _mm256_sub_ps(h1, h0)));
  const __m256 gz = _mm256_sub_ps(b1, b0);
  __m256 dist = lerp8(b0, b1, c.w);
  const float* W = mb.gradient_to_world;
  __m256 wx = apply_row8(W, gx, gy, gz), wy = apply_row8(W + 3, gx, gy, gz), wz = apply_row8(W + 6, gx, gy, gz);
  if (!mb.rigid) {
    const __m256 gln = _mm256_mul_ps(norm8(gx, gy, gz), _mm256_set1_ps(mb.inv_dx));
    const __m256 gwn = norm8(wx, wy, wz);
    const __m256 r = _mm256_blendv_ps(_mm256_set1_ps(1.0f), _mm256_div_ps(gln, gwn),
                                      _mm256_cmp_ps(gwn, _mm256_set1_ps(1e-12f), _CMP_GT_OQ));
    dist = _mm256_mul_ps(dist, r);
    wx = _mm256_mul_ps(wx, r);
    wy = _mm256_mul_ps(wy, r);
    wz = _mm256_mul_ps(wz, r);
  }
  const __m256i member = _mm256_set1_epi32(c.m);
  const __m256 lanes = _mm256_castsi256_ps(mask8(c.lanes));
  const __m256 win = _mm256_and_ps(beats8(dist, member, best.distance, best.which), lanes);
  if (kBlend) {
    // The second best: the old best where this one wins, else this one where it beats the second.
    const __m256 second = _mm256_andnot_ps(win, _mm256_and_ps(beats8(dist, member, best.distance2, best.which2), lanes));
    best.distance2 = _mm256_blendv_ps(_mm256_blendv_ps(best.distance2, dist, second), best.distance, win);
    best.gx2 = _mm256_blendv_ps(_mm256_blendv_ps(best.gx2, wx, second), best.gx, win);
    best.gy2 = _mm256_blendv_ps(_mm256_blendv_ps(best.gy2, wy, second), best.gy, win);
    best.gz2 = _mm256_blendv_ps(_mm256_blendv_ps(best.gz2, wz, second), best.gz, win);
    best.which2 = _mm256_castps_si256(_mm256_blendv_ps(
        _mm256_blendv_ps(_mm256_castsi256_ps(best.which2), _mm256_castsi256_ps(member), second),
        _mm256_castsi256_ps(best.which), win));
  }
  best.distance = _mm256_blendv_ps(best.distance, dist, win);
  best.gx = _mm256_blendv_ps(best.gx, wx, win);
  best.gy = _mm256_blendv_ps(best.gy, wy, win);
  best.gz = _mm256_blendv_ps(best.gz, wz, win);
  best.which = _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(best.which), _mm256_castsi256_ps(member), win));
}

// Every pending candidate's lanes, into the best of its group.
LEMAN_AVX2 LEMAN_INLINE void wide_resolve(const std::vector<Member>& members, const WideCandidate* cand,
                                          int count, WideBest* best, bool blend) {
  if (blend)
    for (int j = 0; j < count; ++j) wide_evaluate<true>(members[size_t(cand[j].m)], cand[j], best[cand[j].group]);
  else
    for (int j = 0; j < count; ++j) wide_evaluate<false>(members[size_t(cand[j].m)], cand[j], best[cand[j].group]);
}

// smooth_union() in every lane whose second best is within k of its best.
LEMAN_AVX2 LEMAN_INLINE void wide_smooth_union(WideBest& b, float k) {
  const __m256 kk = _mm256_set1_ps(k), half = _mm256_set1_ps(0.5f), one = _mm256_set1_ps(1.0f);
  const __m256 diff = _mm256_sub_ps(b.distance2, b.distance);
  const __m256 blend = _mm256_and_ps(_mm256_cmp_ps(diff, kk, _CMP_LT_OQ),
                                     _mm256_castsi256_ps(_mm256_cmpgt_epi32(b.which2, _mm256_set1_epi32(-1))));
  const __m256 h = _mm256_add_ps(half, _mm256_mul_ps(half, _mm256_div_ps(diff, kk)));
  const __m256 one_h = _mm256_sub_ps(one, h);
  const __m256 d = _mm256_sub_ps(_mm256_add_ps(b.distance2, _mm256_mul_ps(h, _mm256_sub_ps(b.distance, b.distance2))),
                                 _mm256_mul_ps(_mm256_mul_ps(kk, h), one_h));
  b.distance = _mm256_blendv_ps(b.distance, d, blend);
  b.gx = _mm256_blendv_ps(b.gx, _mm256_add_ps(_mm256_mul_ps(h, b.gx), _mm256_mul_ps(one_h, b.gx2)), blend);
  b.gy = _mm256_blendv_ps(b.gy, _mm256_add_ps(_mm256_mul_ps(h, b.gy), _mm256_mul_ps(one_h, b.gy2)), blend);
  b.gz = _mm256_blendv_ps(b.gz, _mm256_add_ps(_mm256_mul_ps(h, b.gz), _mm256_mul_ps(one_h, b.gz2)), blend);
}

// sample_range() eight points at a time, in runs of several groups: for each group of eight,
// the members whose boxes hold any of them and each one's candidate lanes; then every candidate
// sampled (and earlier whenever the pending candidates fill their slots).
// The candidates of different groups and members are independent, so their reads overlap. The
// result is the least (distance, index) of the samples, whatever order they come in.
LEMAN_AVX2 void sample_range_wide(const Positions& world, long begin, long end, const std::vector<Member>& members,
                                  const float* box_lanes, double far, float blend, VecX& distance, Positions& gradient,
                                  VecXi& which) {
  constexpr int kGroups = 2, kPending = 128;
  WideCandidate cand[kPending];
  const __m256 far8 = _mm256_set1_ps(float(far));  // far is a float (UnionQuery rounds it)
  for (long g0 = begin; g0 < end; g0 += 8 * kGroups) {
    const int groups = int(std::min<long>(kGroups, (end - g0 + 7) / 8));
    WideBest best[kGroups];
    int count = 0;
    for (int q = 0; q < groups; ++q) {
      const long i0 = g0 + 8 * q;
      const int n = int(std::min<long>(8, end - i0));
      __m256 X, Y, Z;
      if (n == 8) {
        load8_points(world.data() + 3 * i0, X, Y, Z);
      } else {
        alignas(32) float px[8], py[8], pz[8];
        for (int l = 0; l < 8; ++l) {  // a short group repeats its last point in the unused lanes
          const long i = i0 + std::min(l, n - 1);
          px[l] = float(world(i, 0));
          py[l] = float(world(i, 1));
          pz[l] = float(world(i, 2));
        }
        X = _mm256_load_ps(px);
        Y = _mm256_load_ps(py);
        Z = _mm256_load_ps(pz);
      }
      best[q] = {far8, _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_set1_epi32(-1),
                 far8, _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_set1_epi32(-1)};
      // Each member's box against the eight points at once (the same test as boxes_holding), for
      // the members whose box meets the points' box, or every member if a coordinate is NaN.
      const int live = (1 << n) - 1;
      const bool nan = _mm256_movemask_ps(_mm256_or_ps(_mm256_cmp_ps(X, X, _CMP_UNORD_Q),
                                                       _mm256_or_ps(_mm256_cmp_ps(Y, Y, _CMP_UNORD_Q),
                                                                    _mm256_cmp_ps(Z, Z, _CMP_UNORD_Q)))) != 0;
      for (size_t base = 0; base < members.size(); base += 64) {
        const size_t in_chunk = std::min<size_t>(64, members.size() - base);
        uint64_t meet = nan ? (in_chunk == 64 ? ~uint64_t(0) : (uint64_t(1) << in_chunk) - 1)
                            : boxes_meeting(X, Y, Z, box_lanes, members.size(), base);
        for (; meet; meet &= meet - 1) {
          const size_t m = base + size_t(__builtin_ctzll(meet));
          const float* b = box_lanes + m / 4 * 24 + m % 4;
          __m256 in = _mm256_and_ps(_mm256_cmp_ps(X, _mm256_broadcast_ss(b), _CMP_GE_OQ),
                                    _mm256_cmp_ps(X, _mm256_broadcast_ss(b + 4), _CMP_LE_OQ));
          in = _mm256_and_ps(in, _mm256_and_ps(_mm256_cmp_ps(Y, _mm256_broadcast_ss(b + 8), _CMP_GE_OQ),
                                               _mm256_cmp_ps(Y, _mm256_broadcast_ss(b + 12), _CMP_LE_OQ)));
          in = _mm256_and_ps(in, _mm256_and_ps(_mm256_cmp_ps(Z, _mm256_broadcast_ss(b + 16), _CMP_GE_OQ),
                                               _mm256_cmp_ps(Z, _mm256_broadcast_ss(b + 20), _CMP_LE_OQ)));
          const int lanes = _mm256_movemask_ps(in) & live;
          if (!lanes) continue;
          if (count == kPending) {
            wide_resolve(members, cand, count, best, blend > 0);
            count = 0;
          }
          if (wide_candidate(members[m], int(m), X, Y, Z, lanes, far8, cand[count])) cand[count++].group = q;
        }
      }
    }
    wide_resolve(members, cand, count, best, blend > 0);
    for (int q = 0; q < groups; ++q) {
      const long i0 = g0 + 8 * q;
      const int n = int(std::min<long>(8, end - i0));
      if (blend > 0) wide_smooth_union(best[q], blend);
      if (n == 8) {
        const __m256 dist = best[q].distance;
        _mm256_storeu_pd(distance.data() + i0, _mm256_cvtps_pd(_mm256_castps256_ps128(dist)));
        _mm256_storeu_pd(distance.data() + i0 + 4, _mm256_cvtps_pd(_mm256_extractf128_ps(dist, 1)));
        store8_points(gradient.data() + 3 * i0, best[q].gx, best[q].gy, best[q].gz);
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(which.data() + i0), best[q].which);
        continue;
      }
      alignas(32) float d[8], gx[8], gy[8], gz[8];
      alignas(32) int w[8];
      _mm256_store_ps(d, best[q].distance);
      _mm256_store_ps(gx, best[q].gx);
      _mm256_store_ps(gy, best[q].gy);
      _mm256_store_ps(gz, best[q].gz);
      _mm256_store_si256(reinterpret_cast<__m256i*>(w), best[q].which);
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
#endif

}  // namespace

UnionQuery::UnionQuery(std::vector<Placed> placed) : placed_(std::move(placed)) {
  far_ = 1e30;
  for (const auto& p : placed_) {
    check(p.level_set.valid(), "union query: a muscle has no level set");
    far_ = std::min(far_, p.level_set.exterior_width());
  }
  if (placed_.empty()) far_ = 1.0;
  far_ = double(float(far_));  // the kernels compare in single precision
  std::vector<Aff3> xf;
  for (const auto& p : placed_) xf.push_back(p.world_from_local);
  set_transforms(xf);
}

void UnionQuery::set_level_set(size_t i, LevelSet level_set) {
  check(i < placed_.size(), "union query: no muscle " + std::to_string(i));
  check(level_set.valid(), "union query: a muscle has no level set");
  placed_[i].level_set = std::move(level_set);
  far_ = 1e30;
  for (const auto& p : placed_) far_ = std::min(far_, p.level_set.exterior_width());
  far_ = double(float(far_));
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
    const double inv_dx = 1.0 / placed_[i].level_set.voxel_size();
    mb.inv_dx = float(inv_dx);
    const Aff3 index_from_world = Eigen::Scaling(inv_dx) * local_from_world;
    const Mat3 gradient_to_world = local_from_world.linear().transpose() * inv_dx;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        mb.index_from_world[4 * r + c] = float(index_from_world.linear()(r, c));
        mb.gradient_to_world[3 * r + c] = float(gradient_to_world(r, c));
      }
      mb.index_from_world[4 * r + 3] = float(index_from_world.translation()[r]);
    }
    mb.rigid = (A.transpose() * A - Mat3::Identity()).cwiseAbs().maxCoeff() < 1e-9;
    const Vec3 sv = mb.rigid ? Vec3(1, 1, 1) : Vec3(Eigen::JacobiSVD<Mat3>(A).singularValues());
    mb.stretch_min = float(sv.minCoeff());
    mb.stretch_max = float(sv.maxCoeff());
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
                             Positions& gradient, VecXi& which, float blend) const {
#if defined(LEMAN_HAVE_WIDE)
  if (wide()) {
    sample_range_wide(world, begin, end, members_, box_lanes_.data(), far_, blend, distance, gradient, which);
    return;
  }
#endif
  CandidateSlots cand(members_.size());
  sample_range(world, begin, end, members_, box_lanes_.data(), far_, blend, cand.data(), distance, gradient,
               which);
}

UnionSample UnionQuery::query(const Vec3& world, double blend) const {
  const Positions p = world.transpose();
  VecX d(1);
  Positions g(1, 3);
  VecXi w(1);
  sample_rows(p, 0, 1, d, g, w, checked_blend(blend));
  return {d[0], g.row(0).transpose(), w[0]};
}

void UnionQuery::query(const Positions& world, VecX& distance, Positions& gradient, VecXi& which,
                       double blend) const {
  const long n = world.rows();
  distance.resize(n);
  gradient.resize(n, 3);
  which.resize(n);
  query_rows(world, n, distance, gradient, which, blend);
}

void UnionQuery::query_rows(const Positions& world, long count, VecX& distance, Positions& gradient,
                            VecXi& which, double blend) const {
  check(count >= 0 && count <= world.rows(), "union query: row count out of range");
  const float k = checked_blend(blend);
  if (distance.size() < count) distance.resize(count);
  if (gradient.rows() < count) gradient.resize(count, 3);
  if (which.size() < count) which.resize(count);
  tbb::parallel_for(tbb::blocked_range<long>(0, count, 256), [&](const tbb::blocked_range<long>& r) {
    sample_rows(world, r.begin(), r.end(), distance, gradient, which, k);
  });
}

float UnionQuery::checked_blend(double blend) const {
  check(blend >= 0 && blend < 1, "union query: the blend radius must be within [0, 1) m");
  return float(blend);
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
