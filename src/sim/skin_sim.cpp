#include "sim/skin_sim.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include <chrono>
#include <cmath>

#include "core/error.h"
#include "core/kernel.h"

namespace leman::model {
namespace {

using Clock = std::chrono::steady_clock;

bool all_finite(const Positions& x) {
  return tbb::parallel_reduce(
      tbb::blocked_range<long>(0, x.rows(), 8192), true,
      [&](const tbb::blocked_range<long>& br, bool ok) {
        return ok && x.middleRows(br.begin(), br.end() - br.begin()).allFinite();
      },
      [](bool a, bool b) { return a && b; });
}

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// The first-order move along the sampled gradient g that takes a point at distance d out to
// `target`. The gradient's squared length is floored at 0.25: where the interpolant is flat
// (inside a thin muscle, at a crease) a tiny gradient must not ask for a huge step.
Eigen::RowVector3d gradient_push(const Eigen::RowVector3d& g, double d, double target) {
  return g * ((target - d) / std::max(g.squaredNorm(), 0.25));
}

// The local step's springs at one vertex i (x row-major, three doubles per vertex), as the
// residual they leave against the system matrix: the sum over its springs k of
// d * (pull[k] / |d| - weight[k]), d = x_i - x_other[k], the first term 0 for springs shorter
// than 1e-12. (pull / |d| is the spring's best direction at its rest length, Bouaziz et al.
// 2014; weight * d is the spring's row of the matrix times x.) Four springs at a time, each in
// its own lane: lane l takes springs l, l + 4, l + 8, ... and the lanes are added as
// (0 + 1) + (2 + 3). The scalar and the AVX2 version below do the same operations in the same
// order (no multiply-add is contracted), so they agree bit for bit.
LEMAN_INLINE void spring_sum_scalar(const double* x, long i, const int* other, const double* pull,
                                    const double* weight, int count, double out[3]) {
  const double* xi = x + 3 * i;
  double s[3][4] = {{0, 0, 0, 0}, {0, 0, 0, 0}, {0, 0, 0, 0}};
  for (int k = 0; k < count; ++k) {
    const double* xj = x + 3 * size_t(other[k]);
    const double d0 = xi[0] - xj[0], d1 = xi[1] - xj[1], d2 = xi[2] - xj[2];
    const double len = std::sqrt((d0 * d0 + d1 * d1) + d2 * d2);
    const double f = (len > 1e-12 ? pull[k] / len : 0.0) - weight[k];
    s[0][k % 4] += d0 * f;
    s[1][k % 4] += d1 * f;
    s[2][k % 4] += d2 * f;
  }
  for (int c = 0; c < 3; ++c) out[c] = (s[c][0] + s[c][1]) + (s[c][2] + s[c][3]);
}

// The residual of vertex i: its constant part, less its diagonal times x_i, plus its springs'.
LEMAN_INLINE double residual_of(const double* base, const double* diag, const double* x, long i, int c,
                                double springs) {
  return (base[3 * i + c] - diag[i] * x[3 * i + c]) + springs;
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
__attribute__((target("avx2"))) void spring_sums_avx2(const double* x, long begin, long end, const int* start,
                                                      const int* other, const double* pull, const double* weight,
                                                      const double* base, const double* diag, double* rhs) {
  const __m256d tiny = _mm256_set1_pd(1e-12);
  for (long i = begin; i < end; ++i) {
    const double* xi = x + 3 * i;
    const __m256d x0 = _mm256_set1_pd(xi[0]), x1 = _mm256_set1_pd(xi[1]), x2 = _mm256_set1_pd(xi[2]);
    __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0;
    const int k0 = start[i], k1 = start[i + 1];
    for (int k = k0; k < k1; k += 4) {  // whole groups: the lists are padded
      const long j0 = 3 * long(other[k]), j1 = 3 * long(other[k + 1]), j2 = 3 * long(other[k + 2]),
                 j3 = 3 * long(other[k + 3]);
      const __m256d d0 = _mm256_sub_pd(x0, _mm256_setr_pd(x[j0], x[j1], x[j2], x[j3]));
      const __m256d d1 = _mm256_sub_pd(x1, _mm256_setr_pd(x[j0 + 1], x[j1 + 1], x[j2 + 1], x[j3 + 1]));
      const __m256d d2 = _mm256_sub_pd(x2, _mm256_setr_pd(x[j0 + 2], x[j1 + 2], x[j2 + 2], x[j3 + 2]));
      const __m256d len = _mm256_sqrt_pd(
          _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(d0, d0), _mm256_mul_pd(d1, d1)), _mm256_mul_pd(d2, d2)));
      // Padding lanes fail the length test and add f = 0 times d = 0.
      const __m256d f = _mm256_sub_pd(
          _mm256_and_pd(_mm256_div_pd(_mm256_loadu_pd(pull + k), len), _mm256_cmp_pd(len, tiny, _CMP_GT_OQ)),
          _mm256_loadu_pd(weight + k));
      s0 = _mm256_add_pd(s0, _mm256_mul_pd(d0, f));
      s1 = _mm256_add_pd(s1, _mm256_mul_pd(d1, f));
      s2 = _mm256_add_pd(s2, _mm256_mul_pd(d2, f));
    }
    alignas(32) double t[3][4];
    _mm256_store_pd(t[0], s0);
    _mm256_store_pd(t[1], s1);
    _mm256_store_pd(t[2], s2);
    for (int c = 0; c < 3; ++c)
      rhs[3 * i + c] = residual_of(base, diag, x, i, c, (t[c][0] + t[c][1]) + (t[c][2] + t[c][3]));
  }
}
#else
void spring_sums_avx2(const double*, long, long, const int*, const int*, const double*, const double*, const double*,
                      const double*, double*) {}
#endif

}  // namespace

SkinSim::SkinSim(const Rig& rig, const SimSettings& settings, double dt)
    : rig_(&rig), s_(settings), h_(dt), n_(rig.skin.mesh.vertices.rows()) {
  check(dt > 0 && std::isfinite(dt), "simulation: time step must be positive");
  check(n_ > 0, "simulation: the skin has no vertices");
  size_near_scratch();
  const SkinRest& sk = rig.skin;
  const Positions& X = sk.mesh.vertices;
  mass_ = (sk.area * s_.density).cwiseMax(1e-12);
  w_tissue_ = sk.tissue_stiffness.cwiseProduct(sk.area);
  c_tissue_ = sk.tissue_damping.cwiseProduct(sk.area);
  // Material defined per length / per area so it does not change with resolution: an edge's
  // weight is k * (area it represents) / rest_length^2.
  const VecX& area = sk.area;
  for (const auto& [i, j] : mesh::unique_edges(sk.mesh.triangles)) {
    const double len = (X.row(i) - X.row(j)).norm();
    const double a = (area[i] + area[j]) / 2.0;
    springs_.push_back({i, j, len * (1.0 - s_.tension), s_.stretch * a / std::max(len * len, 1e-16)});
  }
  for (const auto& [i, j] : mesh::opposite_vertex_pairs(sk.mesh.triangles)) {
    const double len = (X.row(i) - X.row(j)).norm();
    const double a = (area[i] + area[j]) / 2.0;
    springs_.push_back({i, j, len, s_.bend * a / std::max(len * len, 1e-16)});
  }
  const double inv_h2 = 1.0 / (h_ * h_);
  w_pin_ = VecX::Zero(n_);
  diag_.resize(n_);
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(size_t(n_) + springs_.size() * 4);
  double max_diag = 0;
  for (const auto& sp : springs_) max_diag = std::max(max_diag, sp.weight);
  for (long i = 0; i < n_; ++i) {
    if (sk.pin_link[i] >= 0) w_pin_[i] = 1e4 * (mass_[i] * inv_h2 + w_tissue_[i] + 10 * max_diag);
    diag_[i] = mass_[i] * inv_h2 + w_tissue_[i] + c_tissue_[i] / h_ + w_pin_[i];
    trip.emplace_back(i, i, diag_[i]);
  }
  for (const auto& sp : springs_) {
    trip.emplace_back(sp.i, sp.i, sp.weight);
    trip.emplace_back(sp.j, sp.j, sp.weight);
    trip.emplace_back(sp.i, sp.j, -sp.weight);
    trip.emplace_back(sp.j, sp.i, -sp.weight);
  }
  {
    std::vector<int> count(size_t(n_) + 1, 0);
    for (const auto& sp : springs_) {
      ++count[size_t(sp.i) + 1];
      ++count[size_t(sp.j) + 1];
    }
    // Each vertex's list padded to a multiple of four with springs to itself of weight 0 (they
    // add 0 times d = 0): the local step reads whole groups of four.
    for (long i = 0; i < n_; ++i) count[size_t(i) + 1] = count[size_t(i)] + (count[size_t(i) + 1] + 3) / 4 * 4;
    vertex_spring_start_ = count;
    spring_other_.resize(size_t(count.back()));
    spring_pull_.assign(size_t(count.back()), 0.0);
    spring_weight_.assign(size_t(count.back()), 0.0);
    for (long i = 0; i < n_; ++i)
      std::fill(spring_other_.begin() + count[size_t(i)], spring_other_.begin() + count[size_t(i) + 1], int(i));
    for (const auto& sp : springs_) {
      const int a = count[size_t(sp.i)]++, b = count[size_t(sp.j)]++;
      spring_other_[size_t(a)] = sp.j;
      spring_other_[size_t(b)] = sp.i;
      spring_pull_[size_t(a)] = spring_pull_[size_t(b)] = sp.weight * sp.rest;
      spring_weight_[size_t(a)] = spring_weight_[size_t(b)] = sp.weight;
    }
  }
  system_.resize(n_, n_);
  system_.setFromTriplets(trip.begin(), trip.end());
  solver_.factorize(system_);
  x_ = X;
  v_ = Positions::Zero(n_, 3);
  anchors_.resize(n_, 3);
  pins_.resize(n_, 3);
  y_.resize(n_, 3);
  xk_.resize(n_, 3);
  prev_.resize(n_, 3);
  rhs_.resize(n_, 3);
  base_.resize(n_, 3);
  // Scratch of the contact passes, sized for every vertex once so the step never allocates.
  dist_.resize(n_);
  grad_.resize(n_, 3);
  which_.resize(n_);
  probe_x_.resize(n_, 3);
  push_.resize(n_, 3);
  probe_at_.resize(n_, 3);
  probe_clear_.resize(n_);
  flag_.resize(size_t(n_));
  for (auto* list : {&probe_, &moved_, &moved_next_, &stuck_, &lifted_, &lifted_next_, &resample_})
    list->reserve(size_t(n_));
  final_dist_.resize(n_);
  final_which_.resize(n_);
  for (long i = 0; i < n_; ++i)
    if (sk.pin_link[i] >= 0) pinned_.push_back(i);
  stuck_which_.reserve(size_t(n_));
  near_.reserve(rig.muscle_sets.size());
  motion_.reserve(rig.muscle_sets.size());
  contact_ = VecXi::Constant(n_, -1);
  {
    std::vector<std::vector<int>> ring(static_cast<size_t>(n_));
    for (const auto& [i, j] : mesh::unique_edges(sk.mesh.triangles)) {
      ring[size_t(i)].push_back(j);
      ring[size_t(j)].push_back(i);
    }
    ring_start_.assign(size_t(n_) + 1, 0);
    for (long i = 0; i < n_; ++i) ring_start_[size_t(i) + 1] = ring_start_[size_t(i)] + int(ring[size_t(i)].size());
    ring_.reserve(size_t(ring_start_.back()));
    for (const auto& r : ring) ring_.insert(ring_.end(), r.begin(), r.end());
  }
  tolerance_ = 0.02 * rig.voxel_size;
  contact_normal_ = Positions::Zero(n_, 3);
}

void SkinSim::set_drag(long vertex, const Vec3& target, double stiffness) {
  check(vertex >= 0 && vertex < n_, "drag: no skin vertex " + std::to_string(vertex));
  check(stiffness >= 0 && std::isfinite(stiffness) && stiffness < 1e9 && target.allFinite(),
        "drag: the stiffness must be within [0, 1e9) N/m and the target finite");
  if (vertex != drag_vertex_ || stiffness != drag_stiffness_) {
    Eigen::SparseMatrix<double> a = system_;
    a.coeffRef(vertex, vertex) += stiffness;
    solver_.factorize(a);
  }
  drag_vertex_ = vertex;
  drag_target_ = target;
  drag_stiffness_ = stiffness;
}

void SkinSim::clear_drag() {
  if (drag_vertex_ < 0) return;
  drag_vertex_ = -1;
  drag_stiffness_ = 0;
  solver_.factorize(system_);
}

void SkinSim::targets(const std::vector<Iso3>& joints, Positions& anchors, Positions& pins) const {
  const SkinRest& sk = rig_->skin;
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i) {
      anchors.row(i) = (joints[size_t(sk.anchor_link[i])] * Vec3(sk.anchor_local.row(i))).transpose();
      if (sk.pin_link[i] >= 0)
        pins.row(i) = (joints[size_t(sk.pin_link[i])] * Vec3(sk.pin_local.row(i))).transpose();
      else
        pins.row(i) = anchors.row(i);
    }
  });
}

void SkinSim::reset(const std::vector<Iso3>& joints, const implicit::UnionQuery& muscles) {
  size_near_scratch();
  targets(joints, anchors_, pins_);
  lift_anchors(muscles);
  const SkinRest& sk = rig_->skin;
  for (long i = 0; i < n_; ++i) x_.row(i) = sk.pin_link[i] >= 0 ? pins_.row(i) : anchors_.row(i);
  v_.setZero();
  anchors_prev_ = anchors_;
  muscles_prev_.clear();
  for (size_t m = 0; m < muscles.size(); ++m) muscles_prev_.push_back(muscles.placed(m).world_from_local);
  StepReport r;
  react(muscles, r);
  v_.setZero();
}

StepReport SkinSim::step(const std::vector<Iso3>& joints, const implicit::UnionQuery& muscles) {
  const auto t0 = Clock::now();
  StepReport r;
  size_near_scratch();
  const double h = h_, inv_h2 = 1.0 / (h * h);
  targets(joints, anchors_, pins_);
  lift_anchors(muscles);
  // Inertia: y = x + h v + h^2 g, after mass-proportional damping; and the parts of the
  // right-hand side that do not change between iterations: inertia, tissue springs to their
  // anchors, implicit tissue damping relative to the anchor's motion, pins. The iterations start
  // from y.
  const double keep = 1.0 / (1.0 + h * s_.damping);
  const Eigen::RowVector3d gh2 = (s_.gravity * h * h).transpose();
  Positions& base = base_;
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i) {
      prev_.row(i) = x_.row(i);
      v_.row(i) *= keep;
      y_.row(i) = x_.row(i) + h * v_.row(i) + gh2;
      const Eigen::RowVector3d va = (anchors_.row(i) - anchors_prev_.row(i)) / h;
      base.row(i) = mass_[i] * inv_h2 * y_.row(i) + w_tissue_[i] * anchors_.row(i) +
                    c_tissue_[i] / h * (x_.row(i) + h * va) + w_pin_[i] * pins_.row(i);
      xk_.row(i) = y_.row(i);
    }
  });
  // The drag spring is implicit like the others: its stiffness sits in the factorised matrix
  // (refactorised when the drag starts or changes stiffness), its target in the right-hand side.
  if (drag_vertex_ >= 0) base.row(drag_vertex_) += drag_stiffness_ * drag_target_.transpose();
  r.ms_forces = ms_between(t0, Clock::now());
  // Whether xk_ is finite: the inertial prediction's positions, then each solve's result (a
  // contact pass on finite positions keeps them finite).
  bool finite = s_.iterations > 0 || all_finite(xk_);
  for (int it = 0; it < s_.iterations; ++it) {
    const auto ta = Clock::now();
    // Local step: each spring's best direction at its rest length, as the residual of the
    // system against the current iterate, summed per vertex over its own springs in a fixed
    // order (the same on any thread count). A spring is evaluated from both ends: cheaper than
    // storing it for a second pass.
    tbb::parallel_for(tbb::blocked_range<long>(0, n_, 1024), [&](const tbb::blocked_range<long>& br) {
      const int* start = vertex_spring_start_.data();
      if (vector_kernels_ && processor_has_avx2()) {
        spring_sums_avx2(xk_.data(), br.begin(), br.end(), start, spring_other_.data(), spring_pull_.data(),
                         spring_weight_.data(), base.data(), diag_.data(), rhs_.data());
        return;
      }
      for (long i = br.begin(); i < br.end(); ++i) {
        double sum[3];
        spring_sum_scalar(xk_.data(), i, spring_other_.data() + start[i], spring_pull_.data() + start[i],
                          spring_weight_.data() + start[i], start[i + 1] - start[i], sum);
        for (int c = 0; c < 3; ++c) rhs_(i, c) = residual_of(base.data(), diag_.data(), xk_.data(), i, c, sum[c]);
      }
    });
    if (drag_vertex_ >= 0) rhs_.row(drag_vertex_) -= drag_stiffness_ * xk_.row(drag_vertex_);
    const auto tb = Clock::now();
    // Global step: the prefactored system solved for the correction to the iterate, three
    // right-hand sides. (Solving for the correction, not the new positions, keeps the solve's
    // single-precision factor from rounding the positions: its error is relative to the move.)
    r.residual = solver_.solve_and_add(rhs_, xk_);  // NaN if xk_ is not finite after it
    finite = !std::isnan(r.residual);
    const auto tc = Clock::now();
    r.ms_forces += ms_between(ta, tb);
    r.ms_solve += ms_between(tb, tc);
    r.iterations = it + 1;
    // Contacts inside the loop, so the membrane's next local step sees where the muscles put the
    // skin and spreads the push to the neighbours instead of leaving a spike.
    if (muscles.size() > 0 && it + 1 < s_.iterations && finite)
      contacts_in_loop(muscles, xk_, it == 0);
    r.ms_constraints += ms_between(tc, Clock::now());
  }
  if (!finite) {
    // Undo the step rather than spread NaNs; the caller sees finite == false.
    x_ = prev_;
    v_.setZero();
    r.finite = false;
    r.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    return r;
  }
  x_.swap(xk_);  // the next step starts xk_ afresh
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i) v_.row(i) = (x_.row(i) - prev_.row(i)) / h;
  });
  const auto td = Clock::now();
  react(muscles, r);
  for (const long i : pinned_) {
    x_.row(i) = pins_.row(i);
    v_.row(i) = (x_.row(i) - prev_.row(i)) / h;
  }
  measure(muscles, r);
  r.ms_constraints += ms_between(td, Clock::now());
  anchors_prev_.swap(anchors_);  // the next step computes anchors_ afresh
  for (size_t m = 0; m < muscles.size() && m < muscles_prev_.size(); ++m)
    muscles_prev_[m] = muscles.placed(m).world_from_local;
  r.finite = all_finite(x_) && all_finite(v_);
  r.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return r;
}

// Sized for the arena the simulation runs in; grows (outside any parallel loop) only when a step
// runs in an arena with more threads than the last.
void SkinSim::size_near_scratch() {
  const size_t slots = size_t(std::max(1, tbb::this_task_arena::max_concurrency()));
  while (near_scratch_.size() < slots) {
    near_scratch_.emplace_back();
    near_scratch_.back().reserve(rig_->muscle_sets.size());  // a point is near at most every muscle
  }
}

std::vector<implicit::UnionSample>& SkinSim::near_scratch() {
  const int slot = tbb::this_task_arena::current_thread_index();
  check(slot >= 0 && size_t(slot) < near_scratch_.size(), "simulation: a thread outside the step's arena");
  return near_scratch_[size_t(slot)];
}

void SkinSim::lift_anchors(const implicit::UnionQuery& muscles) {
  // Connective tissue ties the skin to the layer under it. When another link's muscle now covers
  // that spot (the forearm folded onto the biceps), the tissue attaches to the surface that is
  // there instead of dragging the skin into the muscle. The same passes as the skin's contacts:
  // a batch sample and a push along the nearest muscle's gradient for every anchor, then
  // crease-aware pushes for the anchors that push left inside (each pass samples only the
  // anchors the previous one moved; the others were outside and have not moved).
  if (muscles.size() == 0) return;
  project_contacts(muscles, anchors_, nullptr, false, nullptr, lifted_);
  for (int pass = 1; pass < 4 && !lifted_.empty(); ++pass) {
    project_contacts(muscles, anchors_, nullptr, true, &lifted_, lifted_next_);
    lifted_.swap(lifted_next_);
  }
}

Vec3 SkinSim::contact_push(const implicit::UnionQuery& muscles, const Vec3& p, double fat,
                           std::vector<implicit::UnionSample>& found) const {
  muscles.near(p, fat, found);
  // Platt & Barr 1988: move a vertex below its fat offset back onto the offset surface. Where
  // muscles overlap (a crease), every muscle the vertex is too close to is a linearised
  // constraint n_m . dx >= fat - d_m; Hildreth's iteration finds the smallest move satisfying all
  // of them, so the vertex leaves the crease instead of bouncing from one muscle into another.
  const size_t k = std::min<size_t>(found.size(), 8);
  Vec3 nrm[8];
  double need[8], lambda[8] = {0, 0, 0, 0, 0, 0, 0, 0}, most = 0;
  for (size_t c = 0; c < k; ++c) {
    const double gn = found[c].gradient.norm();
    nrm[c] = gn > 1e-9 ? Vec3(found[c].gradient / gn) : Vec3::Zero();
    // Aim a little outside: the trilinear distance is accurate to a fraction of a voxel, and a
    // vertex left just inside would be picked up again on every pass.
    need[c] = gn > 1e-9 ? (fat + tolerance_ - found[c].distance) / std::max(gn, 0.5) : 0.0;
    most = std::max(most, need[c]);
  }
  Vec3 dx = Vec3::Zero();
  // A sweep that changes nothing has reached the fixed point: every later one would repeat it.
  for (int sweep = 0; sweep < 20; ++sweep) {
    bool changed = false;
    for (size_t c = 0; c < k; ++c) {
      const double delta = std::max(-lambda[c], need[c] - nrm[c].dot(dx));
      if (delta == 0) continue;
      lambda[c] += delta;
      dx += delta * nrm[c];
      changed = true;
    }
    if (!changed) break;
  }
  // Nearly opposite constraints (skin pinched between two muscles) ask for a long move that the
  // linearisation does not justify: take a bounded step and re-linearise on the next pass.
  const double cap = 2.0 * most, len = dx.norm();
  if (len > cap && len > 0) dx *= cap / len;
  return dx;
}

void SkinSim::sample_union(const implicit::UnionQuery& muscles, const Positions& x,
                           const std::vector<long>* only) {
  if (!only) {
    muscles.query(x, dist_, grad_, which_);
    return;
  }
  // probe_x_ and the outputs are sized for every vertex once: a subset fills their first rows.
  tbb::parallel_for(tbb::blocked_range<size_t>(0, only->size(), 4096), [&](const tbb::blocked_range<size_t>& br) {
    for (size_t k = br.begin(); k < br.end(); ++k) probe_x_.row(long(k)) = x.row((*only)[k]);
  });
  muscles.query_rows(probe_x_, long(only->size()), dist_, grad_, which_);
}

int SkinSim::project_contacts(const implicit::UnionQuery& muscles, Positions& x, Positions* normals,
                              bool creases, const std::vector<long>* only, std::vector<long>& moved) {
  const VecX& fat = rig_->skin.fat;
  const VecXi& pinned = rig_->skin.pin_link;
  sample_union(muscles, x, only);
  moved.clear();
  const long count = only ? long(only->size()) : n_;
  // Every vertex's push depends on its own position only: computed in parallel, applied in order.
  // The first pass pushes along the nearest muscle's gradient; the next ones resolve creases
  // between muscles exactly.
  tbb::parallel_for(tbb::blocked_range<long>(0, count, 512), [&](const tbb::blocked_range<long>& br) {
    std::vector<implicit::UnionSample>& scratch = near_scratch();
    for (long k = br.begin(); k < br.end(); ++k) {
      const long i = only ? (*only)[size_t(k)] : k;
      if (pinned[i] >= 0 || which_[k] < 0 || dist_[k] >= fat[i] - tolerance_) {
        push_.row(k).setZero();
        continue;
      }
      const Vec3 dx = creases ? contact_push(muscles, Vec3(x.row(i)), fat[i], scratch)
                              : Vec3(gradient_push(grad_.row(k), dist_[k], fat[i] + tolerance_).transpose());
      push_.row(k) = dx.transpose();
    }
  });
  tbb::parallel_for(tbb::blocked_range<long>(0, count, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long k = br.begin(); k < br.end(); ++k) {
      const long i = only ? (*only)[size_t(k)] : k;
      const Vec3 dx = push_.row(k).transpose();
      const double len = dx.norm();
      flag_[size_t(k)] = len > 0;
      if (len <= 0) continue;
      x.row(i) += dx.transpose();
      if (normals) {
        normals->row(i) = (dx / len).transpose();
        contact_[i] = which_[k];
      }
    }
  });
  list_flagged(count, only, moved);
  return int(moved.size());
}

void SkinSim::contacts_in_loop(const implicit::UnionQuery& muscles, Positions& x, bool first) {
  const VecX& fat = rig_->skin.fat;
  const VecXi& pinned = rig_->skin.pin_link;
  if (first) {
    probe_at_ = x;
    probe_clear_ = VecX::Zero(n_);
  }
  // The union's value is a distance: it changes by at most as much as the point moves (the
  // trilinear interpolant of a sampled distance slightly more, hence the margin). A vertex that
  // has moved less than its clearance since it was last sampled is still outside its fat.
  constexpr double kLipschitz = 1.25;
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 4096), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i)
      flag_[size_t(i)] = pinned[i] < 0 && (first || (x.row(i) - probe_at_.row(i)).squaredNorm() >=
                                                         probe_clear_[i] * probe_clear_[i]);
  });
  list_flagged(n_, nullptr, probe_);
  sample_union(muscles, x, &probe_);
  // Each sampled vertex is updated from its own sample only: in parallel.
  tbb::parallel_for(tbb::blocked_range<size_t>(0, probe_.size(), 2048), [&](const tbb::blocked_range<size_t>& br) {
    for (size_t k = br.begin(); k < br.end(); ++k) {
      const long i = probe_[k];
      const double d = dist_[long(k)];
      if (which_[long(k)] < 0 || d >= fat[i] - tolerance_) {
        probe_at_.row(i) = x.row(i);
        probe_clear_[i] = (d - (fat[i] - tolerance_)) / kLipschitz;
        continue;
      }
      x.row(i) += gradient_push(grad_.row(long(k)), d, fat[i] + tolerance_);
      contact_[i] = which_[long(k)];
      probe_at_.row(i) = x.row(i);
      probe_clear_[i] = 0;  // sample it again next time
    }
  });
}

void SkinSim::list_flagged(long count, const std::vector<long>* only, std::vector<long>& out) const {
  out.clear();
  for (long k = 0; k < count; ++k)
    if (flag_[size_t(k)]) out.push_back(only ? (*only)[size_t(k)] : k);
}

void SkinSim::react(const implicit::UnionQuery& muscles, StepReport& r) {
  if (muscles.size() == 0) return;
  contact_.setConstant(-1);
  // First a push along the nearest muscle's gradient for everyone, then crease-aware passes for
  // the few vertices that landed inside another muscle. Only a vertex that a pass moved can be
  // inside after it: the others were sampled outside and have not moved since.
  project_contacts(muscles, x_, &contact_normal_, false, nullptr, moved_);
  // Every later move of this step is of a vertex in moved_ or of a pinned one (put back on its
  // pin after this): the rest of this sample still holds when the step is measured.
  final_dist_ = dist_;
  final_which_ = which_;
  resample_.assign(moved_.begin(), moved_.end());
  resample_.insert(resample_.end(), pinned_.begin(), pinned_.end());
  for (int pass = 1; pass < 3 && !moved_.empty(); ++pass) {
    project_contacts(muscles, x_, &contact_normal_, true, &moved_, moved_next_);
    moved_.swap(moved_next_);
  }
  // Vertices still short of their fat sit in deep creases: keep walking just those out, each pass
  // re-linearising on the muscles around them (a bounded step per pass).
  const VecX& fat = rig_->skin.fat;
  stuck_.clear();
  stuck_which_.clear();
  sample_union(muscles, x_, &moved_);
  for (size_t k = 0; k < moved_.size(); ++k) {
    const long i = moved_[k];
    if (which_[long(k)] >= 0 && dist_[long(k)] < fat[i] - tolerance_) {
      stuck_.push_back(i);
      stuck_which_.push_back(which_[long(k)]);
    }
  }
  for (int pass = 0; pass < 32 && !stuck_.empty(); ++pass) {
    size_t keep = 0;
    for (size_t k = 0; k < stuck_.size(); ++k) {
      const long i = stuck_[k];
      const Vec3 dx = contact_push(muscles, Vec3(x_.row(i)), fat[i] - tolerance_, near_);
      const double len = dx.norm();
      if (len <= 0) continue;  // outside every muscle's offset now
      x_.row(i) += dx.transpose();
      contact_normal_.row(i) = (dx / len).transpose();
      if (contact_[i] < 0) contact_[i] = stuck_which_[k];
      stuck_which_[keep] = stuck_which_[k];
      stuck_[keep++] = i;
    }
    stuck_.resize(keep);
    stuck_which_.resize(keep);
  }
  // Still short after all that: the vertex is wedged where the linearisation keeps failing (a
  // deep crease between three muscles), or pinched where two muscles leave less room than its
  // fat on both sides. Its ring of neighbours is outside, so restart it from their centre and
  // push from there: to its fat offset, and where that fails, at least out of every muscle (the
  // fat gives way; the muscles do not).
  for (const long i : stuck_) {
    Vec3 centre = Vec3::Zero();
    const int a = ring_start_[size_t(i)], b = ring_start_[size_t(i) + 1];
    if (b == a) continue;
    for (int k = a; k < b; ++k) centre += Vec3(x_.row(ring_[size_t(k)]));
    centre /= double(b - a);
    Vec3 p = centre;
    bool out = false;
    for (const double target : {fat[i] - tolerance_, 0.0}) {
      p = centre;
      for (int pass = 0; pass < 8 && !out; ++pass) {
        const Vec3 dx = contact_push(muscles, p, target, near_);
        if (dx.norm() <= 0)
          out = true;
        else
          p += dx;
      }
      if (out) break;
    }
    const Vec3 dx = p - Vec3(x_.row(i));
    if (dx.norm() > 0) contact_normal_.row(i) = dx.normalized().transpose();
    x_.row(i) = p.transpose();
  }
  // Velocity: remove the inward normal component relative to the muscle's own motion, keep the
  // tangential component scaled by (1 - friction) so the skin slides over the muscle. A point
  // on muscle m now was at motion[m] * p a step ago.
  motion_.clear();
  for (size_t m = 0; m < muscles.size(); ++m)
    motion_.push_back(m < muscles_prev_.size() ? Aff3(muscles_prev_[m] * muscles.placed(m).world_from_local.inverse())
                                               : Aff3::Identity());
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i) {
      const int m = contact_[i];
      if (m < 0) continue;
      const Vec3 p = x_.row(i);
      const Eigen::RowVector3d vm = ((p - motion_[size_t(m)] * p) / h_).transpose();
      const Eigen::RowVector3d nrm = contact_normal_.row(i);
      Eigen::RowVector3d vr = v_.row(i) - vm;
      double vn = vr.dot(nrm);
      if (vn < 0) vn = 0;
      const Eigen::RowVector3d vt = vr - vr.dot(nrm) * nrm;
      v_.row(i) = vm + vn * nrm + (1.0 - s_.friction) * vt;
    }
  });
  r.contacts = int((contact_.array() >= 0).count());
}

void SkinSim::measure(const implicit::UnionQuery& muscles, StepReport& r) {
  r.max_penetration = 0;
  r.max_pinned_penetration = 0;
  r.max_fat_violation = 0;
  if (muscles.size() == 0) return;
  sample_union(muscles, x_, &resample_);
  for (size_t k = 0; k < resample_.size(); ++k) {
    final_dist_[resample_[k]] = dist_[long(k)];
    final_which_[resample_[k]] = which_[long(k)];
  }
  // The largest of each over the skin (a maximum does not depend on the order it is taken in).
  struct Most {
    double free = 0, pinned = 0, fat = 0;
  };
  const VecX& fat = rig_->skin.fat;
  const VecXi& pin = rig_->skin.pin_link;
  const Most most = tbb::parallel_reduce(
      tbb::blocked_range<long>(0, n_, 4096), Most(),
      [&](const tbb::blocked_range<long>& br, Most m) {
        for (long i = br.begin(); i < br.end(); ++i) {
          if (final_which_[i] < 0) continue;
          if (pin[i] >= 0) {
            m.pinned = std::max(m.pinned, -final_dist_[i]);
            continue;
          }
          m.free = std::max(m.free, -final_dist_[i]);
          m.fat = std::max(m.fat, fat[i] - final_dist_[i]);
        }
        return m;
      },
      [](Most a, const Most& b) {
        a.free = std::max(a.free, b.free);
        a.pinned = std::max(a.pinned, b.pinned);
        a.fat = std::max(a.fat, b.fat);
        return a;
      });
  r.max_penetration = most.free;
  r.max_pinned_penetration = most.pinned;
  r.max_fat_violation = most.fat;
}

double SkinSim::elastic_energy(const Positions& x, const std::vector<Iso3>& joints) const {
  Positions anchors(n_, 3), pins(n_, 3);
  targets(joints, anchors, pins);
  double e = 0;
  for (const auto& sp : springs_) {
    const double len = (x.row(sp.i) - x.row(sp.j)).norm();
    e += 0.5 * sp.weight * (len - sp.rest) * (len - sp.rest);
  }
  for (long i = 0; i < n_; ++i) {
    e += 0.5 * w_tissue_[i] * (x.row(i) - anchors.row(i)).squaredNorm();
    e += 0.5 * w_pin_[i] * (x.row(i) - pins.row(i)).squaredNorm();
  }
  return e;
}

void SkinSim::set_state(const SimState& st) {
  check(st.x.rows() == n_ && st.v.rows() == n_ && st.anchors_prev.rows() == n_ && st.x.allFinite() &&
            st.v.allFinite() && st.anchors_prev.allFinite(),
        "simulation: the saved state does not fit this skin (" + std::to_string(st.x.rows()) + " vertices, the skin has " +
            std::to_string(n_) + ")");
  check(st.muscles_prev.size() == rig_->muscle_sets.size(), "simulation: the saved state has " +
                                                               std::to_string(st.muscles_prev.size()) + " muscles, the rig " +
                                                               std::to_string(rig_->muscle_sets.size()));
  x_ = st.x;
  v_ = st.v;
  anchors_prev_ = st.anchors_prev;
  muscles_prev_ = st.muscles_prev;
}

void SkinSim::elastic_gradient(const Positions& x, const std::vector<Iso3>& joints, Positions& g) const {
  Positions anchors(n_, 3), pins(n_, 3);
  targets(joints, anchors, pins);
  g = Positions::Zero(n_, 3);
  for (const auto& sp : springs_) {
    const Eigen::RowVector3d d = x.row(sp.i) - x.row(sp.j);
    const double len = d.norm();
    if (len < 1e-300) continue;
    const Eigen::RowVector3d f = sp.weight * (len - sp.rest) / len * d;
    g.row(sp.i) += f;
    g.row(sp.j) -= f;
  }
  for (long i = 0; i < n_; ++i)
    g.row(i) += w_tissue_[i] * (x.row(i) - anchors.row(i)) + w_pin_[i] * (x.row(i) - pins.row(i));
}

}  // namespace leman::model
