#include "sim/skin_sim.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include <algorithm>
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
    edge_rest_.push_back(len);
  }
  stretch_edges_ = springs_.size();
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
  for (auto* list : {&probe_, &moved_, &moved_next_, &stuck_, &lifted_, &lifted_next_, &lift_list_, &resample_})
    list->reserve(size_t(n_));
  final_dist_.resize(n_);
  final_which_.resize(n_);
  for (long i = 0; i < n_; ++i)
    if (sk.pin_link[i] >= 0) pinned_.push_back(i);
  // Joint planes: each vertex that keeps to one stays on its rest side of it by its margin.
  side_joint_.setConstant(n_, 2, -1);
  side_sign_.setZero(n_, 2);
  side_margin_.setZero(n_, 2);
  const AnchorBlend& ab = rig.anchor_blend;
  if (ab.side_joint.rows() == n_ && ab.side_along.rows() == n_ && ab.side_margin.rows() == n_)
    for (long i = 0; i < n_; ++i) {
      if (sk.pin_link[i] >= 0 || ab.side_joint(i, 0) < 0) continue;
      for (int k = 0; k < 2; ++k) {
        side_joint_(i, k) = ab.side_joint(i, k);
        side_sign_(i, k) = ab.side_along(i, k) < 0 ? -1.0 : 1.0;
        side_margin_(i, k) = ab.side_margin(i, k);
      }
      sided_.push_back(i);
    }
  plane_c_.assign(ab.parent.size(), Vec3::Zero());
  plane_n_.assign(ab.parent.size(), Vec3::Zero());
  plane_ok_.assign(ab.parent.size(), 0);
  inv_mass_ = mass_.cwiseInverse();
  for (const long i : pinned_) inv_mass_[i] = 0;
  if (s_.strain_limit > 0) {  // the strain limiting's edges per vertex (CSR) and its scratch
    vertex_edge_start_.assign(size_t(n_) + 1, 0);
    for (size_t e = 0; e < stretch_edges_; ++e) {
      ++vertex_edge_start_[size_t(springs_[e].i) + 1];
      ++vertex_edge_start_[size_t(springs_[e].j) + 1];
    }
    for (long i = 0; i < n_; ++i) vertex_edge_start_[size_t(i) + 1] += vertex_edge_start_[size_t(i)];
    vertex_edges_.resize(size_t(vertex_edge_start_.back()));
    std::vector<int> fill(vertex_edge_start_.begin(), vertex_edge_start_.end() - 1);
    for (size_t e = 0; e < stretch_edges_; ++e) {
      vertex_edges_[size_t(fill[size_t(springs_[e].i)]++)] = int(e);
      vertex_edges_[size_t(fill[size_t(springs_[e].j)]++)] = int(e);
    }
    edge_stamp_.assign(stretch_edges_, -1);
    vertex_stamp_.assign(size_t(n_), -1);
    strain_moved_.reserve(size_t(n_));
    strain_next_.reserve(size_t(n_));
  }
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
  if (settings.self_collision) {
    std::vector<char> fixed(size_t(n_), 0);
    for (const long i : pinned_) fixed[size_t(i)] = 1;
    self_ = std::make_unique<SelfCollision>(sk.mesh.triangles, X, fixed);
    // The contact thickness: a millimetre, or less on a fine skin, so that neighbours two rings
    // apart on a mildly compressed skin are not taken for a fold.
    double edges = 0;
    const Triangles& T = sk.mesh.triangles;
    for (long t = 0; t < T.rows(); ++t)
      for (int k = 0; k < 3; ++k) edges += (X.row(T(t, k)) - X.row(T(t, (k + 1) % 3))).norm();
    self_options_.thickness = settings.self_thickness > 0
                                  ? settings.self_thickness
                                  : std::min(0.001, 0.3 * edges / std::max<double>(3.0 * double(T.rows()), 1.0));
  }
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
      anchors.row(i) = rig_->anchor_at(i, joints).transpose();
      if (sk.pin_link[i] >= 0)
        pins.row(i) = (joints[size_t(sk.pin_link[i])] * Vec3(sk.pin_local.row(i))).transpose();
      else
        pins.row(i) = anchors.row(i);
    }
  });
}

void SkinSim::place_planes(const std::vector<Iso3>& joints) {
  for (size_t c = 0; c < plane_ok_.size(); ++c) plane_ok_[c] = rig_->side_plane(c, joints, plane_c_[c], plane_n_[c]);
}

void SkinSim::keep_sides(Positions& x) {
  tbb::parallel_for(tbb::blocked_range<size_t>(0, sided_.size(), 2048), [&](const tbb::blocked_range<size_t>& br) {
    for (size_t k = br.begin(); k < br.end(); ++k) {
      const long i = sided_[k];
      // The smallest move onto both sides of the (at most two) planes there are now.
      const Vec3 p = x.row(i);
      Vec3 dir[2];
      double need[2];
      size_t count = 0;
      bool off = false;
      for (int s = 0; s < 2; ++s) {
        need[count] = side_need(i, s, p, dir[count]);
        off = off || need[count] > 0;
        if (!dir[count].isZero()) ++count;
      }
      if (off) x.row(i) += smallest_move(dir, need, count).transpose();
    }
  });
}

void SkinSim::reset(const std::vector<Iso3>& joints, const implicit::UnionQuery& muscles) {
  size_near_scratch();
  place_planes(joints);
  targets(joints, anchors_, pins_);
  lift_anchors(muscles, false);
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
  place_planes(joints);
  targets(joints, anchors_, pins_);  // where the tissue anchors and the pins are now
  lift_anchors(muscles, true);       // anchors that another link's muscle covers move onto it
  predict();                         // inertia, and the right-hand side's constant part
  r.ms_forces = ms_between(t0, Clock::now());
  if (!iterate(muscles, r)) {        // local springs, global solve, contacts in the loop
    // Undo the step rather than spread NaNs; the caller sees finite == false.
    x_ = prev_;
    v_.setZero();
    r.finite = false;
    r.ms = ms_between(t0, Clock::now());
    return r;
  }
  x_.swap(xk_);  // the next step starts xk_ afresh
  limit_strain(r);                   // no edge stretched beyond the limit (the contacts win after)
  update_velocities();
  const auto td = Clock::now();
  react(muscles, r);                 // Platt & Barr: out of the muscles, sliding over them
  hold_pins();
  self_collide(r);                   // nothing through itself
  measure(muscles, r);
  r.ms_constraints += ms_between(td, Clock::now()) - r.ms_self;  // self-collision reported apart
  remember_placement(muscles);
  r.finite = all_finite(x_) && all_finite(v_);
  r.ms = ms_between(t0, Clock::now());
  return r;
}

void SkinSim::predict() {
  const double h = h_, inv_h2 = 1.0 / (h * h);
  // Inertia: y = x + h v + h^2 g, after mass-proportional damping; and the parts of the
  // right-hand side that do not change between iterations: inertia, tissue springs to their
  // anchors, implicit tissue damping relative to the anchor's motion, pins. The iterations start
  // from y.
  const double keep = 1.0 / (1.0 + h * s_.damping);
  const Eigen::RowVector3d gh2 = (s_.gravity * h * h).transpose();
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i) {
      prev_.row(i) = x_.row(i);
      v_.row(i) *= keep;
      y_.row(i) = x_.row(i) + h * v_.row(i) + gh2;
      const Eigen::RowVector3d va = (anchors_.row(i) - anchors_prev_.row(i)) / h;
      base_.row(i) = mass_[i] * inv_h2 * y_.row(i) + w_tissue_[i] * anchors_.row(i) +
                     c_tissue_[i] / h * (x_.row(i) + h * va) + w_pin_[i] * pins_.row(i);
      xk_.row(i) = y_.row(i);
    }
  });
  // The drag spring is implicit like the others: its stiffness sits in the factorised matrix
  // (refactorised when the drag starts or changes stiffness), its target in the right-hand side.
  if (drag_vertex_ >= 0) base_.row(drag_vertex_) += drag_stiffness_ * drag_target_.transpose();
}

bool SkinSim::iterate(const implicit::UnionQuery& muscles, StepReport& r) {
  // Whether xk_ is finite: the inertial prediction's positions, then each solve's result (a
  // contact pass on finite positions keeps them finite).
  bool finite = s_.iterations > 0 || all_finite(xk_);
  for (int it = 0; it < s_.iterations; ++it) {
    const auto ta = Clock::now();
    local_step();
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
    if (muscles.size() > 0 && it + 1 < s_.iterations && finite) contacts_in_loop(muscles, xk_, it == 0);
    r.ms_constraints += ms_between(tc, Clock::now());
  }
  return finite;
}

void SkinSim::local_step() {
  // Each spring's best direction at its rest length, as the residual of the system against the
  // current iterate, summed per vertex over its own springs in a fixed order (the same on any
  // thread count). A spring is evaluated from both ends: cheaper than storing it for a second
  // pass.
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 1024), [&](const tbb::blocked_range<long>& br) {
    const int* start = vertex_spring_start_.data();
    if (vector_kernels_ && processor_has_avx2()) {
      spring_sums_avx2(xk_.data(), br.begin(), br.end(), start, spring_other_.data(), spring_pull_.data(),
                       spring_weight_.data(), base_.data(), diag_.data(), rhs_.data());
      return;
    }
    for (long i = br.begin(); i < br.end(); ++i) {
      double sum[3];
      spring_sum_scalar(xk_.data(), i, spring_other_.data() + start[i], spring_pull_.data() + start[i],
                        spring_weight_.data() + start[i], start[i + 1] - start[i], sum);
      for (int c = 0; c < 3; ++c) rhs_(i, c) = residual_of(base_.data(), diag_.data(), xk_.data(), i, c, sum[c]);
    }
  });
  if (drag_vertex_ >= 0) rhs_.row(drag_vertex_) -= drag_stiffness_ * xk_.row(drag_vertex_);
}

void SkinSim::limit_strain(StepReport& r) {
  if (!(s_.strain_limit > 0)) return;  // ms_strain stays exactly 0
  const auto t0 = Clock::now();
  // Provot's strain limiting: an edge longer than the limit has its ends pulled together to it,
  // each by its inverse mass (pinned ends stay). Gauss-Seidel in a fixed order: first every
  // edge, then, up to fifteen more passes, only the edges at the vertices the pass before moved
  // (a correction can stretch a neighbour), until one corrects nothing. The order depends on
  // nothing but the positions, so the result does not depend on threads. It runs before the
  // contact pass, which wins where the two disagree (a vertex is never pulled into a muscle); the
  // velocities follow from the positions.
  constexpr int kPasses = 16;
  const double limit = s_.strain_limit, limit2 = limit * limit;
  static_assert(Positions::IsRowMajor, "positions are rows of three");
  double* x = x_.data();
  // Corrects edge e if it is too long; its moved ends join `moved` (once a pass, by stamp).
  const auto correct = [&](size_t e, int pass, std::vector<int>& moved) {
    const Spring& sp = springs_[e];
    double* a = x + 3 * long(sp.i);
    double* b = x + 3 * long(sp.j);
    const double d0 = b[0] - a[0], d1 = b[1] - a[1], d2 = b[2] - a[2];
    const double len2 = d0 * d0 + d1 * d1 + d2 * d2, rest = edge_rest_[e];
    if (len2 <= limit2 * rest * rest) return false;
    const double wa = inv_mass_[sp.i], wb = inv_mass_[sp.j];
    if (wa + wb == 0) return false;
    const double len = std::sqrt(len2), c = (len - limit * rest) / (len * (wa + wb));
    a[0] += wa * c * d0;
    a[1] += wa * c * d1;
    a[2] += wa * c * d2;
    b[0] -= wb * c * d0;
    b[1] -= wb * c * d1;
    b[2] -= wb * c * d2;
    for (const int v : {sp.i, sp.j})
      if (inv_mass_[v] > 0 && vertex_stamp_[size_t(v)] != pass) {
        vertex_stamp_[size_t(v)] = pass;
        moved.push_back(v);
      }
    return true;
  };
  ++stamp_base_;  // stamps of this step: stamp_base_ * kPasses + pass, never seen before
  const int base = stamp_base_ * kPasses;
  strain_moved_.clear();
  for (size_t e = 0; e < stretch_edges_; ++e) r.strain_limited += correct(e, base, strain_moved_);
  for (int pass = 1; pass < kPasses && !strain_moved_.empty(); ++pass) {
    strain_next_.clear();
    for (const int v : strain_moved_)
      for (int k = vertex_edge_start_[size_t(v)]; k < vertex_edge_start_[size_t(v) + 1]; ++k) {
        const int e = vertex_edges_[size_t(k)];
        if (edge_stamp_[size_t(e)] == base + pass) continue;
        edge_stamp_[size_t(e)] = base + pass;
        r.strain_limited += correct(size_t(e), base + pass, strain_next_);
      }
    strain_moved_.swap(strain_next_);
  }
  r.ms_strain = ms_between(t0, Clock::now());
}

void SkinSim::update_velocities() {
  const double h = h_;
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i) v_.row(i) = (x_.row(i) - prev_.row(i)) / h;
  });
}

void SkinSim::hold_pins() {
  for (const long i : pinned_) {
    x_.row(i) = pins_.row(i);
    v_.row(i) = (x_.row(i) - prev_.row(i)) / h_;
  }
}

void SkinSim::self_collide(StepReport& r) {
  if (!self_) return;  // ms_self stays exactly 0
  const auto t0 = Clock::now();
  r.self = self_->resolve(prev_, x_, self_options_);
  for (const int i : self_->changed()) {
    v_.row(i) = (x_.row(i) - prev_.row(i)) / h_;
    resample_.push_back(i);
  }
  // Sampled again for the measurement, each once.
  std::sort(resample_.begin(), resample_.end());
  resample_.erase(std::unique(resample_.begin(), resample_.end()), resample_.end());
  r.ms_self = ms_between(t0, Clock::now());
}

void SkinSim::remember_placement(const implicit::UnionQuery& muscles) {
  anchors_prev_.swap(anchors_);  // the next step computes anchors_ afresh
  for (size_t m = 0; m < muscles.size() && m < muscles_prev_.size(); ++m)
    muscles_prev_[m] = muscles.placed(m).world_from_local;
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

