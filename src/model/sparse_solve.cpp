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

// A row of the work array as one vector (one wide register where the processor has them).
typedef double Row4 __attribute__((vector_size(32), aligned(8), may_alias));

// Forward sweep (L y = b) over a part's supernodes in order. A supernode's columns are
// consecutive and share their rows below it, so its entries are one small dense lower triangle
// and one dense block. The block is stored in panels of four columns (the last one narrower),
// each row's four values together: a panel is streamed once, its four columns' values held in
// registers, and each row below is read and written once per supernode, not once per entry.
// `scratch` holds a row per row below the supernode with the most.
template <int W>
LEMAN_INLINE void panel_forward(const double* v, const Row4* y, int m, Row4* t) {
  for (int r = 0; r < m; ++r, v += W) {
    Row4 a = v[0] * y[0];
    if (W > 1) a += v[1] * y[1];
    if (W > 2) a += v[2] * y[2];
    if (W > 3) a += v[3] * y[3];
    t[r] += a;
  }
}

template <int W>
LEMAN_INLINE void panel_backward(const double* v, const Row4* z, int m, Row4* y) {
  Row4 a0 = {0, 0, 0, 0}, a1 = a0, a2 = a0, a3 = a0;
  for (int r = 0; r < m; ++r, v += W) {
    a0 += v[0] * z[r];
    if (W > 1) a1 += v[1] * z[r];
    if (W > 2) a2 += v[2] * z[r];
    if (W > 3) a3 += v[3] * z[r];
  }
  y[0] -= a0;
  if (W > 1) y[1] -= a1;
  if (W > 2) y[2] -= a2;
  if (W > 3) y[3] -= a3;
}

LEMAN_WIDE void sweep_forward(const int* first, const int* width, const int* row_start, const int* target,
                              const size_t* value_start, const double* value, size_t supernodes, double* w,
                              double* scratch) {
  Row4* x = reinterpret_cast<Row4*>(w);
  Row4* t = reinterpret_cast<Row4*>(scratch);
  for (size_t s = 0; s < supernodes; ++s) {
    const int k = width[s], m = row_start[s + 1] - row_start[s];
    Row4* y = x + first[s];
    const double* v = value + value_start[s];
    for (int c = 0; c < k; ++c)  // the triangle, column by column
      for (int c2 = c + 1; c2 < k; ++c2) y[c2] -= *v++ * y[c];
    if (m == 0) continue;
    for (int r = 0; r < m; ++r) t[r] = Row4{0, 0, 0, 0};
    for (int c = 0; c < k; c += 4) {
      const int panel = std::min(4, k - c);
      switch (panel) {
        case 4: panel_forward<4>(v, y + c, m, t); break;
        case 3: panel_forward<3>(v, y + c, m, t); break;
        case 2: panel_forward<2>(v, y + c, m, t); break;
        default: panel_forward<1>(v, y + c, m, t); break;
      }
      v += size_t(m) * size_t(panel);
    }
    const int* to = target + row_start[s];
    for (int r = 0; r < m; ++r) x[to[r]] -= t[r];
  }
}

// Backward sweep (L^T y = z), supernodes last first: the rows below (final already) gathered
// once, each panel's four column sums over them, then the triangle from its last column up.
LEMAN_WIDE void sweep_backward(const int* first, const int* width, const int* row_start, const int* row,
                               const size_t* value_start, const double* value, size_t supernodes, double* w,
                               double* scratch) {
  Row4* x = reinterpret_cast<Row4*>(w);
  Row4* z = reinterpret_cast<Row4*>(scratch);
  for (size_t s = supernodes; s-- > 0;) {
    const int k = width[s], m = row_start[s + 1] - row_start[s];
    Row4* y = x + first[s];
    const double* tri = value + value_start[s];
    const double* v = tri + size_t(k) * size_t(k - 1) / 2;
    if (m > 0) {
      const int* from = row + row_start[s];
      for (int r = 0; r < m; ++r) z[r] = x[from[r]];
      for (int c = 0; c < k; c += 4) {
        const int panel = std::min(4, k - c);
        switch (panel) {
          case 4: panel_backward<4>(v, z, m, y + c); break;
          case 3: panel_backward<3>(v, z, m, y + c); break;
          case 2: panel_backward<2>(v, z, m, y + c); break;
          default: panel_backward<1>(v, z, m, y + c); break;
        }
        v += size_t(m) * size_t(panel);
      }
    }
    // The triangle's entries of column c are at tri[c k - c (c + 1) / 2 + (c2 - c - 1)], c2 > c.
    for (int c = k - 1; c >= 0; --c) {
      const double* t = tri + size_t(c) * size_t(k) - size_t(c) * size_t(c + 1) / 2;
      const int n = k - 1 - c;  // t[i] multiplies y[c + 1 + i]
      Row4 a0 = {0, 0, 0, 0}, a1 = a0;  // two partial sums: half the chain of adds
      int i = 0;
      for (; i + 2 <= n; i += 2) {
        a0 += t[i] * y[c + 1 + i];
        a1 += t[i + 1] * y[c + 2 + i];
      }
      if (i < n) a0 += t[i] * y[c + 1 + i];
      y[c] -= a0 + a1;
    }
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
      for (int c = 0; c < k; ++c)  // the triangle: column c's first k - 1 - c entries
        for (int p = colptr[j + c]; p < colptr[j + c] + (k - 1 - c); ++p) part.value.push_back(vals[p]);
      const int below = colptr[j + 1] - colptr[j] - (k - 1);  // rows below the supernode
      for (int q = 0; q < below; ++q) {
        const int r = rows[colptr[j] + (k - 1) + q];
        part.row.push_back(r);
        part.target.push_back(target_of(r));
      }
      for (int c0 = 0; c0 < k; c0 += 4)  // the block, in panels of four columns
        for (int q = 0; q < below; ++q)
          for (int c = c0; c < std::min(k, c0 + 4); ++c) part.value.push_back(vals[colptr[j + c] + (k - 1 - c) + q]);
      most_below = std::max(most_below, size_t(below));
      part.row_start.push_back(int(part.row.size()));
      part.value_start.push_back(part.value.size());
      if (s == 2)
        for (int c = 0; c < k; ++c) serial += double(colptr[j + c + 1] - colptr[j + c] + 1);
      j += k;
    }
  }
  for (Part* part : {&side_[0], &side_[1], &top_}) part->scratch.assign(4 * most_below, 0.0);
  serial_fraction_ = total > 0 ? serial / total : 1.0;
  work_.assign(4 * (size_t(n) + 2 * size_t(nt)), 0.0);
}

void Prefactored3::forward(Part& p) {
  sweep_forward(p.first.data(), p.width.data(), p.row_start.data(), p.target.data(), p.value_start.data(),
                p.value.data(), p.first.size(), work_.data(), p.scratch.data());
}

void Prefactored3::backward(Part& p) {
  sweep_backward(p.first.data(), p.width.data(), p.row_start.data(), p.row.data(), p.value_start.data(),
                 p.value.data(), p.first.size(), work_.data(), p.scratch.data());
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
