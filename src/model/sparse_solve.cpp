#include "model/sparse_solve.h"

#include <tbb/parallel_invoke.h>

#include <iostream>  // Eigen/MetisSupport uses std::cerr without including it
#include <Eigen/MetisSupport>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <numeric>

#include "core/error.h"
#include "core/kernel.h"

// The sweeps work on rows of 4 doubles (x, y, z, unused) so one wide register holds a row.
namespace leman::model {
namespace {

// Forward sweep over columns of L: each column's row subtracts its multiple from the rows below.
LEMAN_WIDE void sweep_forward(const int* column, const int* start, const int* target, const double* value,
                              size_t columns, double* w) {
  for (size_t k = 0; k < columns; ++k) {
    const double* y = w + 4 * size_t(column[k]);
    const double y0 = y[0], y1 = y[1], y2 = y[2], y3 = y[3];
    for (int p = start[k]; p < start[k + 1]; ++p) {
      double* t = w + 4 * size_t(target[p]);
      const double l = value[p];
      t[0] -= l * y0;
      t[1] -= l * y1;
      t[2] -= l * y2;
      t[3] -= l * y3;
    }
  }
}

// Backward sweep (L^T), last column first: each row gathers from the rows below it.
LEMAN_WIDE void sweep_backward(const int* column, const int* start, const int* row, const double* value,
                               size_t columns, double* w) {
  for (size_t k = columns; k-- > 0;) {
    double* y = w + 4 * size_t(column[k]);
    double s0 = y[0], s1 = y[1], s2 = y[2], s3 = y[3];
    for (int p = start[k]; p < start[k + 1]; ++p) {
      const double* r = w + 4 * size_t(row[p]);
      const double l = value[p];
      s0 -= l * r[0];
      s1 -= l * r[1];
      s2 -= l * r[2];
      s3 -= l * r[3];
    }
    y[0] = s0;
    y[1] = s1;
    y[2] = s2;
    y[3] = s3;
  }
}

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
  for (int s = 0; s < 3; ++s) {
    Part& part = s < 2 ? side_[s] : top_;
    part = Part();
    part.start.push_back(0);
    for (int j = 0; j < n; ++j) {
      if (label[size_t(j)] != s) continue;
      part.column.push_back(j);
      for (int p = colptr[j]; p < colptr[j + 1]; ++p) {
        const int r = rows[p];
        part.row.push_back(r);
        part.target.push_back(s < 2 && label[size_t(r)] == 2 ? n + s * nt + top_slot[size_t(r)] : r);
        part.value.push_back(vals[p]);
      }
      part.start.push_back(int(part.row.size()));
      if (s == 2) serial += double(colptr[j + 1] - colptr[j] + 1);
    }
  }
  serial_fraction_ = total > 0 ? serial / total : 1.0;
  work_.assign(4 * (size_t(n) + 2 * size_t(nt)), 0.0);
}

void Prefactored3::forward(const Part& p) {
  sweep_forward(p.column.data(), p.start.data(), p.target.data(), p.value.data(), p.column.size(), work_.data());
}

void Prefactored3::backward(const Part& p) {
  sweep_backward(p.column.data(), p.start.data(), p.row.data(), p.value.data(), p.column.size(), work_.data());
}

void Prefactored3::solve(const Positions& b, Positions& x) {
  const size_t n = size_t(n_), nt = top_rows_.size();
  double* w = work_.data();
  for (size_t i = 0; i < n; ++i) {
    double* y = w + 4 * size_t(perm_[i]);
    y[0] = b(long(i), 0);
    y[1] = b(long(i), 1);
    y[2] = b(long(i), 2);
    y[3] = 0;
  }
  std::fill(work_.begin() + long(4 * n), work_.end(), 0.0);
  // L y = b (unit diagonal, stored strictly lower): the two sides at once, then the top.
  tbb::parallel_invoke([&] { forward(side_[0]); }, [&] { forward(side_[1]); });
  for (size_t k = 0; k < nt; ++k) {
    double* y = w + 4 * size_t(top_rows_[k]);
    const double* a = w + 4 * (n + k);
    const double* c = w + 4 * (n + nt + k);
    for (int q = 0; q < 4; ++q) y[q] += a[q] + c[q];
  }
  forward(top_);
  for (size_t j = 0; j < n; ++j)
    for (int q = 0; q < 4; ++q) w[4 * j + size_t(q)] *= inv_diag_[j];
  // L^T y = D^-1 L^-1 b: the top first, then the two sides at once.
  backward(top_);
  tbb::parallel_invoke([&] { backward(side_[0]); }, [&] { backward(side_[1]); });
  x.resize(n_, 3);
  for (size_t i = 0; i < n; ++i) {
    const double* y = w + 4 * size_t(perm_[i]);
    x(long(i), 0) = y[0];
    x(long(i), 1) = y[1];
    x(long(i), 2) = y[2];
  }
}

}  // namespace leman::model
