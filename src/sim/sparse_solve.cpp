#include "sim/sparse_solve.h"

#include <tbb/parallel_invoke.h>

#include <iostream>  // Eigen/MetisSupport uses std::cerr without including it
#include <Eigen/MetisSupport>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <type_traits>

#include "core/error.h"
#include "core/kernel.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <cpuid.h>
#include <immintrin.h>
#endif

// The work array holds rows of 4 doubles (x, y, z, unused): one wide register per row.
namespace leman::model {
namespace {

// A row of the work array, or four consecutive doubles, as one vector.
typedef double Row4 __attribute__((vector_size(32), aligned(8), may_alias));

// (Helpers taking and returning vectors are always inlined: no call passes one, whatever the
// compiled processor's calling convention for them would be.)
#if defined(__clang__)
#pragma clang diagnostic ignored "-Wpsabi"
#elif defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif
typedef float Factor4 __attribute__((vector_size(16), aligned(4), may_alias));
typedef float Factor8 __attribute__((vector_size(32), aligned(4), may_alias));

// A supernode's columns are consecutive and share their rows below it, so its entries are one
// small dense lower triangle and one dense block. The block is stored in panels of kPanel
// columns (the last one narrower); a panel's rows come in groups of eight, the last one of
// four when no more than four rows are left (the last group padded with zeros), and a group
// holds its rows of the panel's first column, then of the second, and so on. The block's
// products are taken in single precision, eight rows of one column per vector multiply, for x,
// y and z in three separate vectors: no lane is idle, and the rows below a supernode are held
// coordinate by coordinate, in single precision, in the part's scratch (x of every row, then y,
// then z). The strictly lower triangle is stored the same way, kPanel columns at a time: their
// own small triangle (column by column), then their rows below them in the supernode, grouped
// like the block's; its sweep runs on the supernode's own columns, also in single precision, in
// the part's `own` scratch.
constexpr int kPanel = 4;

// Joining a column to the supernode before it (its child) stores zeros where the column and the
// run's columns have different rows, and saves gathering and scattering the column's rows
// separately, and a supernode's fixed cost. It joins while the zeros, in factor entries, are at
// most kJoinRow per row of the run plus kJoinSupernode (measured: BM_SkinSolve).
constexpr long kJoinRow = 3, kJoinSupernode = 16;

// The factor goes to half precision when a solve with it is within this of the same solve in
// single precision, relative (Prefactored3::factorize). The solves are for corrections, so such
// an error is relative to the correction; the iterations' own remaining error is far larger
// (docs/simulation.md).
constexpr double kHalfDifference = 1e-2;

// How a block's m rows are grouped (see kPanel).
struct RowGroups {
  int eights, fours;  // groups of eight rows, then none or one group of four
  int padded() const { return 8 * eights + 4 * fours; }
};
inline RowGroups row_groups(int m) {
  const int rest = m % 8;
  return {m / 8 + (rest > 4 ? 1 : 0), rest > 0 && rest <= 4 ? 1 : 0};
}

struct Sweep {
  const int *first, *width, *row_start, *row;  // row: targets (forward) or rows (backward)
  const size_t* value_start;
  const void* value;  // Factor, or half-precision entries for the half sweeps
  size_t supernodes;
  double* work;
  float* scratch;  // the rows below a supernode: three coordinates of `stride` floats each
  size_t stride;
  float* own;  // its own columns: three coordinates of `own_stride` floats each
  size_t own_stride;
};

namespace base {
#include "sim/sparse_sweeps.inc"
}  // namespace base

// The sweeps compiled for the x86-64 baseline and, where the processor has them, for AVX2 with
// fused multiply-adds (chosen once at load time), the factor in single precision or (with F16C)
// in half. The first two round differently: each is deterministic, on any thread count, but
// they do not agree bit for bit with each other.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2,fma,f16c"))), apply_to = function)
#else
#pragma GCC push_options
#pragma GCC target("avx2,fma,f16c")
#endif
#define LEMAN_SWEEPS_AVX
namespace fma {
#include "sim/sparse_sweeps.inc"
}  // namespace fma
#define LEMAN_SWEEPS_HALF
namespace fma_half {
#include "sim/sparse_sweeps.inc"
}  // namespace fma_half
#undef LEMAN_SWEEPS_HALF
#undef LEMAN_SWEEPS_AVX
void sweep_fma(const Sweep& p, bool forward, bool half) {
  if (half)
    forward ? fma_half::forward_body(p) : fma_half::backward_body(p);
  else
    forward ? fma::forward_body(p) : fma::backward_body(p);
}
// Single to half precision, rounded to nearest.
void to_half(const Factor* from, size_t n, std::uint16_t* to) {
  size_t i = 0;
  for (; i + 8 <= n; i += 8)
    _mm_storeu_si128(reinterpret_cast<__m128i*>(to + i), _mm256_cvtps_ph(_mm256_loadu_ps(from + i), _MM_FROUND_TO_NEAREST_INT));
  for (; i < n; ++i) to[i] = _cvtss_sh(from[i], _MM_FROUND_TO_NEAREST_INT);
}
#if defined(__clang__)
#pragma clang attribute pop
#else
#pragma GCC pop_options
#endif
bool processor_converts_half() {
  static const bool yes = [] {
    unsigned a = 0, b = 0, c = 0, d = 0;
    return __get_cpuid(1, &a, &b, &c, &d) && (c & bit_F16C) != 0;
  }();
  return yes;
}
#else
void to_half(const Factor*, size_t, std::uint16_t*) {}
bool processor_converts_half() { return false; }
#endif
void run_sweep(const Sweep& p, bool forward, bool half) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (processor_has_avx2_fma()) return sweep_fma(p, forward, half);
#endif
  forward ? base::forward_body(p) : base::backward_body(p);
}

// Each node's children in a forest (parent -1: a root), in increasing order: child[start[k]]
// to child[start[k + 1] - 1].
struct Children {
  std::vector<int> start, child;
};
Children children_of(const std::vector<int>& parent) {
  const size_t n = parent.size();
  Children c{std::vector<int>(n + 1, 0), std::vector<int>(n, 0)};
  for (size_t k = 0; k < n; ++k)
    if (parent[k] >= 0) ++c.start[size_t(parent[k]) + 1];
  std::partial_sum(c.start.begin(), c.start.end(), c.start.begin());
  std::vector<int> fill(c.start.begin(), c.start.end() - 1);
  for (size_t k = 0; k < n; ++k)
    if (parent[k] >= 0) c.child[size_t(fill[size_t(parent[k])]++)] = int(k);
  return c;
}

// METIS's nested-dissection ordering, then the elimination tree's postorder: the same fill, but
// every subtree's columns consecutive and a column's parent, where it has only one child, the
// next column. The supernodes (runs of columns each the parent of the one before) are then as
// long as the structure allows. Same convention as Eigen's orderings: perm.indices()[new] = old.
struct PostorderedMetis {
  template <typename MatrixType>
  void operator()(const MatrixType& A, Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int>& perm) {
    Eigen::MetisOrdering<int>()(A, perm);
    const int n = int(A.rows());
    if (perm.size() != n) return;
    std::vector<int> new_of(static_cast<size_t>(n));
    for (int k = 0; k < n; ++k) new_of[size_t(perm.indices()[k])] = k;
    // The permuted matrix's rows' entries left of the diagonal (A is symmetric, both triangles).
    std::vector<int> start(size_t(n) + 1, 0), left;
    for (int j = 0; j < A.outerSize(); ++j)
      for (typename MatrixType::InnerIterator it(A, j); it; ++it)
        if (new_of[size_t(it.row())] > new_of[size_t(j)]) ++start[size_t(new_of[size_t(it.row())]) + 1];
    std::partial_sum(start.begin(), start.end(), start.begin());
    left.resize(size_t(start.back()));
    {
      std::vector<int> fill(start.begin(), start.end() - 1);
      for (int j = 0; j < A.outerSize(); ++j)
        for (typename MatrixType::InnerIterator it(A, j); it; ++it) {
          const int r = new_of[size_t(it.row())], c = new_of[size_t(j)];
          if (r > c) left[size_t(fill[size_t(r)]++)] = c;
        }
    }
    // Elimination tree (Liu): row k's entries climb to their current roots, which become k's
    // children; `ancestor` shortcuts the climbs.
    std::vector<int> parent(size_t(n), -1), ancestor(size_t(n), -1);
    for (int k = 0; k < n; ++k)
      for (int e = start[size_t(k)]; e < start[size_t(k) + 1]; ++e)
        for (int i = left[size_t(e)]; i != -1 && i < k;) {
          const int next = ancestor[size_t(i)];
          ancestor[size_t(i)] = k;
          if (next == -1) parent[size_t(i)] = k;
          i = next;
        }
    // Postorder: children in increasing order, each subtree before its root.
    const Children tree = children_of(parent);
    const std::vector<int>& child_start = tree.start;
    const std::vector<int>& child = tree.child;
    std::vector<int> order;  // tree nodes in postorder
    order.reserve(size_t(n));
    std::vector<std::pair<int, int>> stack;  // node, next child to visit
    for (int root = 0; root < n; ++root) {
      if (parent[size_t(root)] >= 0) continue;
      stack.emplace_back(root, child_start[size_t(root)]);
      while (!stack.empty()) {
        auto& [v, c] = stack.back();
        if (c < child_start[size_t(v) + 1]) {
          const int w = child[size_t(c++)];
          stack.emplace_back(w, child_start[size_t(w)]);
        } else {
          order.push_back(v);
          stack.pop_back();
        }
      }
    }
    const Eigen::VectorXi metis = perm.indices();
    for (int k = 0; k < n; ++k) perm.indices()[k] = metis[order[size_t(k)]];
  }
};

}  // namespace

void Prefactored3::factorize(const Eigen::SparseMatrix<double>& A, bool allow_half) {
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, PostorderedMetis> ldlt(A);
  check(ldlt.info() == Eigen::Success, "simulation: the system matrix could not be factorised");
  n_ = A.rows();
  const int n = int(n_);
  // The strictly lower unit factor L (column-major), D, and the fill-reducing permutation.
  Eigen::SparseMatrix<double> L = ldlt.matrixL().nestedExpression();
  L.makeCompressed();
  nonzeros_ = L.nonZeros();
  const int* colptr = L.outerIndexPtr();
  const int* rows = L.innerIndexPtr();
  const double* vals = L.valuePtr();
  const Eigen::VectorXd d = ldlt.vectorD();
  inv_diag_.resize(size_t(n));
  for (int i = 0; i < n; ++i) inv_diag_[size_t(i)] = 1.0 / d[i];
  perm_.resize(size_t(n));
  const auto& P = ldlt.permutationP();
  for (int i = 0; i < n; ++i) perm_[size_t(i)] = P.size() ? P.indices()[i] : i;
  original_.resize(size_t(n));
  for (int i = 0; i < n; ++i) original_[size_t(perm_[size_t(i)])] = i;

  // Elimination tree: a column's parent is its first row below the diagonal. A column only
  // updates rows among its ancestors, so disjoint subtrees can be swept independently.
  std::vector<int> parent(size_t(n), -1);
  std::vector<double> work(static_cast<size_t>(n), 0.0);  // entries in the subtree of each column (+1 a column)
  for (int j = 0; j < n; ++j) {
    for (int p = colptr[j]; p < colptr[j + 1]; ++p)
      if (parent[size_t(j)] < 0 || rows[p] < parent[size_t(j)]) parent[size_t(j)] = rows[p];
    work[size_t(j)] += double(colptr[j + 1] - colptr[j] + 1);
    if (parent[size_t(j)] >= 0) work[size_t(parent[size_t(j)])] += work[size_t(j)];
  }
  const Children tree = children_of(parent);
  const std::vector<int>& child_start = tree.start;
  const std::vector<int>& child = tree.child;
  // Split the heaviest subtree (its root goes to the top part) while that shortens the estimated
  // sweep, the top's work plus the heavier side's; subtrees go to the lighter side, heaviest first.
  const double total = double(nonzeros_ + n_);
  std::vector<int> frontier;
  for (int j = 0; j < n; ++j)
    if (parent[size_t(j)] < 0) frontier.push_back(j);
  auto by_work = [&](int a, int b) { return work[size_t(a)] > work[size_t(b)] || (work[size_t(a)] == work[size_t(b)] && a < b); };
  auto balance = [&](std::vector<int> f, std::vector<int>* side) {
    std::sort(f.begin(), f.end(), by_work);
    double bin[2] = {0, 0};
    for (const int r : f) {
      const int s = bin[1] < bin[0] ? 1 : 0;
      bin[s] += work[size_t(r)];
      if (side) side[s].push_back(r);
    }
    return std::max(bin[0], bin[1]);
  };
  std::vector<int> popped;  // tree roots moved to the top, in order
  double top_work = 0, best = balance(frontier, nullptr);
  size_t best_pops = 0;
  int patience = 2048;  // splits of a forest of two or more trees left without an improvement
  for (int step = 0; step < 8192 && !frontier.empty() && patience > 0; ++step) {
    const auto h = std::min_element(frontier.begin(), frontier.end(), by_work);
    const int r = *h;
    frontier.erase(h);
    popped.push_back(r);
    top_work += double(colptr[r + 1] - colptr[r] + 1);
    for (int c = child_start[size_t(r)]; c < child_start[size_t(r) + 1]; ++c) frontier.push_back(child[size_t(c)]);
    const double estimate = top_work + balance(frontier, nullptr);
    if (estimate < best) {
      best = estimate;
      best_pops = popped.size();
      patience = 2048;
    } else if (frontier.size() > 1) {
      --patience;
    }
    if (top_work > 0.25 * total) break;
  }
  // Replay the best cut.
  std::vector<int> label(size_t(n), -1);  // 0, 1: side; 2: top
  frontier.clear();
  for (int j = 0; j < n; ++j)
    if (parent[size_t(j)] < 0) frontier.push_back(j);
  for (size_t k = 0; k < best_pops; ++k) {
    const int r = popped[k];
    label[size_t(r)] = 2;
    frontier.erase(std::find(frontier.begin(), frontier.end(), r));
    for (int c = child_start[size_t(r)]; c < child_start[size_t(r) + 1]; ++c) frontier.push_back(child[size_t(c)]);
  }
  std::vector<int> roots[2];
  balance(frontier, roots);
  for (int s = 0; s < 2; ++s)
    for (const int r : roots[s]) {
      std::vector<int> stack{r};
      while (!stack.empty()) {
        const int j = stack.back();
        stack.pop_back();
        label[size_t(j)] = s;
        for (int c = child_start[size_t(j)]; c < child_start[size_t(j) + 1]; ++c) stack.push_back(child[size_t(c)]);
      }
    }
  // The top's rows get one copy per side in the work array, where that side's forward sweep
  // subtracts; the copies are added back before the top is swept.
  top_rows_.clear();
  std::vector<int> top_slot(size_t(n), -1);
  for (int j = 0; j < n; ++j)
    if (label[size_t(j)] == 2) {
      top_slot[size_t(j)] = int(top_rows_.size());
      top_rows_.push_back(j);
    }
  const int nt = int(top_rows_.size());
  double serial = 0;
  size_t most_below = 1, most_own = 8;
  std::vector<int> slot(size_t(n), -1);  // a row's place among the rows below the supernode being built
  std::vector<double> dense;
  double stored = 0;
  for (int s = 0; s < 3; ++s) {
    Part& part = s < 2 ? side_[s] : top_;
    part = Part();
    part.row_start.push_back(0);
    part.value_start.push_back(0);
    const auto target_of = [&](int r) { return s < 2 && label[size_t(r)] == 2 ? n + s * nt + top_slot[size_t(r)] : r; };
    for (int j = 0; j < n;) {
      if (label[size_t(j)] != s) {
        ++j;
        continue;
      }
      // A supernode: a run of columns, each the parent of the one before, stored dense. The rows
      // below it are the last column's (a column's rows below its parent are all in the
      // parent's). A column joins when it has exactly the rows of the run below itself, or when
      // the zeros that joining stores cost less than sweeping it apart (its rows gathered and
      // scattered a second time): see kJoinRow and kJoinSupernode.
      int k = 1;
      while (j + k < n && label[size_t(j + k)] == s && parent[size_t(j + k - 1)] == j + k) {
        const long below_now = colptr[j + k] - colptr[j + k - 1];        // the run's rows below it
        const long below_next = colptr[j + k + 1] - colptr[j + k];       // the column's rows below it
        const long zeros = long(k) * (below_next + 1 - below_now);       // new zeros in the run's columns
        if (zeros > kJoinRow * below_now + kJoinSupernode) break;
        ++k;
      }
      const int last = j + k - 1;
      const int below = colptr[last + 1] - colptr[last];  // rows below the supernode
      part.first.push_back(j);
      part.width.push_back(k);
      for (int c = 0; c < k; ++c) part.column.push_back(j + c);
      for (int q = 0; q < below; ++q) {
        const int r = rows[colptr[last] + q];
        slot[size_t(r)] = q;
        part.row.push_back(r);
        part.target.push_back(target_of(r));
      }
      // The run's columns dense: the triangle (column c's rows c + 1 to k - 1, column by
      // column), then the block (column c's rows below, in the order of `row`).
      const size_t tri = size_t(k) * size_t(k - 1) / 2;
      dense.assign(tri + size_t(k) * size_t(below), 0.0);
      for (int c = 0; c < k; ++c)
        for (int p = colptr[j + c]; p < colptr[j + c + 1]; ++p) {
          const int r = rows[p];
          if (r <= last)
            dense[size_t(c) * size_t(k) - size_t(c) * size_t(c + 1) / 2 + size_t(r - j - c - 1)] = vals[p];
          else
            dense[tri + size_t(c) * size_t(below) + size_t(slot[size_t(r)])] = vals[p];
        }
      const auto triangle = [&](int c, int r) {  // column c's entry in row r (c < r < k)
        return Factor(dense[size_t(c) * size_t(k) - size_t(c) * size_t(c + 1) / 2 + size_t(r - c - 1)]);
      };
      const auto block = [&](int c, int q) { return Factor(dense[tri + size_t(c) * size_t(below) + size_t(q)]); };
      // Rows q0 to q0 + count - 1 of a panel, columns c0 to c0 + w - 1, from entry(c, q) (0 past `rows`).
      const auto group = [&](int c0, int w, int q0, int count, int rows, const auto& entry) {
        for (int c = c0; c < c0 + w; ++c)
          for (int q = q0; q < q0 + count; ++q) part.value.push_back(q < rows ? entry(c, q) : Factor(0));
      };
      const auto panel = [&](int c0, int w, int rows, const auto& entry) {
        const RowGroups groups = row_groups(rows);
        for (int g = 0; g < groups.eights; ++g) group(c0, w, 8 * g, 8, rows, entry);
        if (groups.fours) group(c0, w, 8 * groups.eights, 4, rows, entry);
      };
      for (int c0 = 0; c0 < k; c0 += kPanel) {  // the triangle, four columns at a time (see kPanel)
        const int w = std::min(kPanel, k - c0);
        for (int c = 0; c < w; ++c)
          for (int r = c + 1; r < w; ++r) part.value.push_back(triangle(c0 + c, c0 + r));
        panel(c0, w, k - c0 - w, [&](int c, int q) { return triangle(c, c0 + w + q); });
      }
      for (int c0 = 0; c0 < k; c0 += kPanel) panel(c0, std::min(kPanel, k - c0), below, block);  // the block
      most_own = std::max(most_own, size_t(k) + 8);
      most_below = std::max(most_below, size_t(row_groups(below).padded()));
      part.row_start.push_back(int(part.row.size()));
      part.value_start.push_back(part.value.size());
      if (s == 2) serial += double(tri) + double(k) * double(below + 1);
      stored += double(tri) + double(k) * double(below);
      j += k;
    }
  }
  for (Part* part : {&side_[0], &side_[1], &top_}) {
    part->scratch.assign(3 * most_below, 0.0f);
    part->own.assign(3 * most_own, 0.0f);
  }
  stored_ = long(stored);
  serial_fraction_ = stored + double(n) > 0 ? serial / (stored + double(n)) : 1.0;
  work_.assign(4 * (size_t(n) + 2 * size_t(nt)), 0.0);
  half_ = false;
  half_difference_ = 0;
  if (allow_half && n > 0 && processor_has_avx2_fma() && processor_converts_half()) probe_half(A);
}

void Prefactored3::probe_half(const Eigen::SparseMatrix<double>& A) {
  // Probe right-hand sides: A times hashed values in [-1, 1] (a rough solution, the hardest
  // case: the factor's rounding errors come out in the smoothest modes), a constant, and
  // hashed values.
  Positions b(n_, 3), single, half;
  Eigen::VectorXd rough(n_);
  std::uint32_t h = 2463534242u;
  for (long i = 0; i < n_; ++i) {
    h ^= h << 13;
    h ^= h >> 17;
    h ^= h << 5;
    rough[i] = double(h) / 2147483648.0 - 1.0;
    b(i, 1) = 1;
    b(i, 2) = rough[i];
  }
  b.col(0) = A * rough;
  solve(b, single);
  for (Part* p : {&side_[0], &side_[1], &top_}) {
    p->half.resize(p->value.size());
    to_half(p->value.data(), p->value.size(), p->half.data());
  }
  half_ = true;
  solve(b, half);
  double most = 0;
  for (int c = 0; c < 3; ++c) {
    const double d = (half.col(c) - single.col(c)).norm() / std::max(single.col(c).norm(), 1e-300);
    most = std::isfinite(d) ? std::max(most, d) : std::numeric_limits<double>::infinity();
  }
  half_difference_ = most;
  half_ = most <= kHalfDifference;
  for (Part* p : {&side_[0], &side_[1], &top_}) {  // free the other copy
    if (half_)
      std::vector<Factor>().swap(p->value);
    else
      std::vector<std::uint16_t>().swap(p->half);
  }
}

void Prefactored3::sweep_part(Part& p, bool forward) {
  const Sweep sweep{p.first.data(),
                    p.width.data(),
                    p.row_start.data(),
                    forward ? p.target.data() : p.row.data(),
                    p.value_start.data(),
                    half_ ? static_cast<const void*>(p.half.data()) : p.value.data(),
                    p.first.size(),
                    work_.data(),
                    p.scratch.data(),
                    p.scratch.size() / 3,
                    p.own.data(),
                    p.own.size() / 3};
  run_sweep(sweep, forward, half_);
}

void Prefactored3::solve(const Positions& b, Positions& x) {
  x.resize(n_, 3);
  sweep(b, x, false);
}

double Prefactored3::solve_and_add(const Positions& r, Positions& x) {
  check(x.rows() == n_, "solve: the solution to add to has the wrong size");
  return sweep(r, x, true);
}

double Prefactored3::sweep(const Positions& b, Positions& x, bool add) {
  const size_t n = size_t(n_), nt = top_rows_.size();
  double* w = work_.data();
  // A part's rows: read from b (in the factor's order), and after the backward sweep, written
  // to x. Each part's rows are final once its own sweep is done: the forward sweep of the sides
  // updates only their own rows and their copies of the top's.
  const auto load = [&](const Part& p) {
    for (const int j : p.column) {
      const long i = original_[size_t(j)];
      double* y = w + 4 * size_t(j);
      y[0] = b(i, 0);
      y[1] = b(i, 1);
      y[2] = b(i, 2);
      y[3] = 0;
    }
  };
  const auto scale = [&](const Part& p) {
    for (const int j : p.column)
      for (int q = 0; q < 4; ++q) w[4 * size_t(j) + size_t(q)] *= inv_diag_[size_t(j)];
  };
  const auto store = [&](const Part& p) {
    double most = 0;
    bool finite = true;
    for (const int j : p.column) {
      const long i = original_[size_t(j)];
      const double* y = w + 4 * size_t(j);
      for (int c = 0; c < 3; ++c) {
        most = std::max(most, std::abs(y[c]));
        x(i, c) = add ? x(i, c) + y[c] : y[c];
        finite = finite && std::isfinite(x(i, c));
      }
    }
    return finite ? most : std::numeric_limits<double>::quiet_NaN();
  };
  load(top_);
  std::fill(work_.begin() + long(4 * n), work_.end(), 0.0);
  // L y = b (unit diagonal, stored strictly lower): the two sides at once, then the top.
  const auto down = [&](Part& p) {
    load(p);
    sweep_part(p, true);
    scale(p);
  };
  tbb::parallel_invoke([&] { down(side_[0]); }, [&] { down(side_[1]); });
  for (size_t k = 0; k < nt; ++k) {
    double* y = w + 4 * size_t(top_rows_[k]);
    const double* a = w + 4 * (n + k);
    const double* c = w + 4 * (n + nt + k);
    for (int q = 0; q < 4; ++q) y[q] += a[q] + c[q];
  }
  sweep_part(top_, true);
  scale(top_);
  // L^T y = D^-1 L^-1 b: the top first, then the two sides at once.
  sweep_part(top_, false);
  double most[3] = {store(top_), 0, 0};
  tbb::parallel_invoke(
      [&] {
        sweep_part(side_[0], false);
        most[1] = store(side_[0]);
      },
      [&] {
        sweep_part(side_[1], false);
        most[2] = store(side_[1]);
      });
  for (const double m : most)
    if (std::isnan(m)) return m;
  return std::max(most[0], std::max(most[1], most[2]));
}

}  // namespace leman::model
