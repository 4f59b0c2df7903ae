#include "model/sparse_solve.h"

#include <tbb/parallel_invoke.h>

#include <iostream>  // Eigen/MetisSupport uses std::cerr without including it
#include <Eigen/MetisSupport>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numeric>
#include <type_traits>

#include "core/error.h"
#include "core/kernel.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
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

// A supernode's columns are consecutive and share their rows below it, so its entries are one
// small dense lower triangle and one dense block. The block is stored in panels of kPanel
// columns (the last one narrower); a panel's rows come in groups of four (the last group padded
// with zeros), and a group holds its four rows of the panel's first column, then of the
// second, and so on. So one vector multiply does four rows of one column, for x, y and z in
// three separate vectors: no lane is idle, and the rows below a supernode are held
// coordinate by coordinate in the part's scratch (x of every row, then y, then z).
constexpr int kPanel = 4;

struct Sweep {
  const int *first, *width, *row_start, *row;  // row: targets (forward) or rows (backward)
  const size_t* value_start;
  const Factor* value;
  size_t supernodes;
  double* work;
  double* scratch;  // three coordinates of `stride` doubles each
  size_t stride;
};

namespace base {
#include "model/sparse_sweeps.inc"
}  // namespace base
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2,fma"))), apply_to = function)
#else
#pragma GCC push_options
#pragma GCC target("avx2,fma")
#endif
#define LEMAN_SWEEPS_AVX
namespace fma {
#include "model/sparse_sweeps.inc"
}  // namespace fma
#undef LEMAN_SWEEPS_AVX
#if defined(__clang__)
#pragma clang attribute pop
#else
#pragma GCC pop_options
#endif
#endif

// The sweeps compiled for the x86-64 baseline and, where the processor has them, for AVX2 with
// fused multiply-adds (chosen once at load time). The two round differently: each is
// deterministic, on any thread count, but they do not agree bit for bit with each other.
void sweep_forward_base(const Sweep& p) { base::forward_body(p); }
void sweep_backward_base(const Sweep& p) { base::backward_body(p); }
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
__attribute__((target("avx2,fma"))) void sweep_forward_fma(const Sweep& p) { fma::forward_body(p); }
__attribute__((target("avx2,fma"))) void sweep_backward_fma(const Sweep& p) { fma::backward_body(p); }
#else
void sweep_forward_fma(const Sweep& p) { base::forward_body(p); }
void sweep_backward_fma(const Sweep& p) { base::backward_body(p); }
#endif

}  // namespace

void Prefactored3::factorize(const Eigen::SparseMatrix<double>& A) {
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::MetisOrdering<int>> ldlt(A);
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
  std::vector<int> child_start(size_t(n) + 1, 0), child(static_cast<size_t>(n), 0);
  for (int j = 0; j < n; ++j)
    if (parent[size_t(j)] >= 0) ++child_start[size_t(parent[size_t(j)]) + 1];
  std::partial_sum(child_start.begin(), child_start.end(), child_start.begin());
  {
    std::vector<int> fill(child_start.begin(), child_start.end() - 1);
    for (int j = 0; j < n; ++j)
      if (parent[size_t(j)] >= 0) child[size_t(fill[size_t(parent[size_t(j)])]++)] = j;
  }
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
  size_t most_below = 1;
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
      // A supernode: the next column is this one's parent and has its rows but that one (then
      // it has exactly those rows: a column's rows below its parent are all in the parent's).
      int k = 1;
      while (j + k < n && label[size_t(j + k)] == s && colptr[j + k] > colptr[j + k - 1] &&
             rows[colptr[j + k - 1]] == j + k && colptr[j + k] - colptr[j + k - 1] == colptr[j + k + 1] - colptr[j + k] + 1)
        ++k;
      part.first.push_back(j);
      part.width.push_back(k);
      for (int c = 0; c < k; ++c) part.column.push_back(j + c);
      for (int c = 0; c < k; ++c)  // the triangle: column c's first k - 1 - c entries
        for (int p = colptr[j + c]; p < colptr[j + c] + (k - 1 - c); ++p) part.value.push_back(Factor(vals[p]));
      const int below = colptr[j + 1] - colptr[j] - (k - 1);  // rows below the supernode
      for (int q = 0; q < below; ++q) {
        const int r = rows[colptr[j] + (k - 1) + q];
        part.row.push_back(r);
        part.target.push_back(target_of(r));
      }
      const int groups = (below + 3) / 4;
      for (int c0 = 0; c0 < k; c0 += kPanel)  // the block, in panels (see kPanel)
        for (int g = 0; g < groups; ++g)
          for (int c = c0; c < std::min(k, c0 + kPanel); ++c)
            for (int q = 4 * g; q < 4 * g + 4; ++q)
              part.value.push_back(q < below ? Factor(vals[colptr[j + c] + (k - 1 - c) + q]) : Factor(0));
      most_below = std::max(most_below, size_t(4 * groups));
      part.row_start.push_back(int(part.row.size()));
      part.value_start.push_back(part.value.size());
      if (s == 2)
        for (int c = 0; c < k; ++c) serial += double(colptr[j + c + 1] - colptr[j + c] + 1);
      j += k;
    }
  }
  for (Part* part : {&side_[0], &side_[1], &top_}) part->scratch.assign(3 * most_below, 0.0);
  serial_fraction_ = total > 0 ? serial / total : 1.0;
  work_.assign(4 * (size_t(n) + 2 * size_t(nt)), 0.0);
}

void Prefactored3::forward(Part& p) {
  const Sweep sweep{p.first.data(), p.width.data(), p.row_start.data(), p.target.data(), p.value_start.data(),
                    p.value.data(), p.first.size(), work_.data(), p.scratch.data(), p.scratch.size() / 3};
  processor_has_avx2_fma() ? sweep_forward_fma(sweep) : sweep_forward_base(sweep);
}

void Prefactored3::backward(Part& p) {
  const Sweep sweep{p.first.data(), p.width.data(), p.row_start.data(), p.row.data(), p.value_start.data(),
                    p.value.data(), p.first.size(), work_.data(), p.scratch.data(), p.scratch.size() / 3};
  processor_has_avx2_fma() ? sweep_backward_fma(sweep) : sweep_backward_base(sweep);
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
    forward(p);
    scale(p);
  };
  tbb::parallel_invoke([&] { down(side_[0]); }, [&] { down(side_[1]); });
  for (size_t k = 0; k < nt; ++k) {
    double* y = w + 4 * size_t(top_rows_[k]);
    const double* a = w + 4 * (n + k);
    const double* c = w + 4 * (n + nt + k);
    for (int q = 0; q < 4; ++q) y[q] += a[q] + c[q];
  }
  forward(top_);
  scale(top_);
  // L^T y = D^-1 L^-1 b: the top first, then the two sides at once.
  backward(top_);
  double most[3] = {store(top_), 0, 0};
  tbb::parallel_invoke(
      [&] {
        backward(side_[0]);
        most[1] = store(side_[0]);
      },
      [&] {
        backward(side_[1]);
        most[2] = store(side_[1]);
      });
  for (const double m : most)
    if (std::isnan(m)) return m;
  return std::max(most[0], std::max(most[1], most[2]));
}

}  // namespace leman::model
