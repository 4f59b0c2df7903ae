#include "model/sparse_solve.h"

#include <tbb/parallel_invoke.h>

#include <iostream>  // Eigen/MetisSupport uses std::cerr without including it
#include <Eigen/MetisSupport>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numeric>
#include <type_traits>

#include "core/error.h"
#include "core/kernel.h"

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
LEMAN_INLINE Row4 load4(const double* p) { return *reinterpret_cast<const Row4*>(p); }
// Four factor entries (stored in single precision), widened.
typedef float Factor4 __attribute__((vector_size(16), aligned(4), may_alias));
LEMAN_INLINE Row4 load4(const float* p) { return __builtin_convertvector(*reinterpret_cast<const Factor4*>(p), Row4); }
LEMAN_INLINE void store4(double* p, Row4 v) { *reinterpret_cast<Row4*>(p) = v; }
LEMAN_INLINE Row4 splat(double a) { return Row4{a, a, a, a}; }
LEMAN_INLINE double sum4(Row4 a) { return (a[0] + a[1]) + (a[2] + a[3]); }

// A supernode's columns are consecutive and share their rows below it, so its entries are one
// small dense lower triangle and one dense block. The block is stored in panels of kPanel
// columns (the last one narrower); a panel's rows come in groups of four (the last group padded
// with zeros), and a group holds its four rows of the panel's first column, then of the
// second, and so on. So one vector multiply does four rows of one column, for x, y and z in
// three separate vectors: no lane is idle, and the rows below a supernode are held
// coordinate by coordinate in the part's scratch (x of every row, then y, then z).
constexpr int kPanel = 4;

// Forward: t (each coordinate's rows) += the panel times its columns' solved values; the first
// panel of a block sets t instead.
template <int W, bool kFirst>
LEMAN_INLINE void panel_forward(const Factor* v, const Row4* y, int groups, double* tx, double* ty, double* tz) {
  Row4 bx[W], by[W], bz[W];
  for (int c = 0; c < W; ++c) {
    bx[c] = splat(y[c][0]);
    by[c] = splat(y[c][1]);
    bz[c] = splat(y[c][2]);
  }
  for (int g = 0; g < 4 * groups; g += 4, v += 4 * W) {
    Row4 ax = splat(0), ay = ax, az = ax;
    if (!kFirst) {
      ax = load4(tx + g);
      ay = load4(ty + g);
      az = load4(tz + g);
    }
    for (int c = 0; c < W; ++c) {
      const Row4 l = load4(v + 4 * c);
      ax += l * bx[c];
      ay += l * by[c];
      az += l * bz[c];
    }
    store4(tx + g, ax);
    store4(ty + g, ay);
    store4(tz + g, az);
  }
}

// Backward: each of the panel's columns -= its column of the panel times z (the rows below).
// Narrow panels keep U sets of sums over alternate groups (added at the end), so that their few
// chains of dependent adds do not wait on each other's latency.
template <int W>
LEMAN_INLINE void panel_backward(const Factor* v, const double* zx, const double* zy, const double* zz, int groups,
                                 Row4* y) {
  constexpr int U = W == 1 ? 4 : W == 2 ? 2 : 1;
  Row4 ax[U][W], ay[U][W], az[U][W];
  for (int u = 0; u < U; ++u)
    for (int c = 0; c < W; ++c) ax[u][c] = ay[u][c] = az[u][c] = splat(0);
  // Group g of the panel into sum set u.
  const auto one = [&](int g, int u) __attribute__((always_inline)) {
    const Row4 x = load4(zx + 4 * g), yy = load4(zy + 4 * g), z = load4(zz + 4 * g);
    const Factor* l = v + size_t(4 * W) * size_t(g);
    for (int c = 0; c < W; ++c) {
      const Row4 lc = load4(l + 4 * c);
      ax[u][c] += lc * x;
      ay[u][c] += lc * yy;
      az[u][c] += lc * z;
    }
  };
  int g = 0;
  for (; g + U <= groups; g += U)
    for (int u = 0; u < U; ++u) one(g + u, u);
  for (int u = 0; g + u < groups; ++u) one(g + u, u);
  for (int u = 1; u < U; ++u)
    for (int c = 0; c < W; ++c) {
      ax[0][c] += ax[u][c];
      ay[0][c] += ay[u][c];
      az[0][c] += az[u][c];
    }
  for (int c = 0; c < W; ++c) y[c] -= Row4{sum4(ax[0][c]), sum4(ay[0][c]), sum4(az[0][c]), 0};
}

// f(std::integral_constant<int, w>()) for a panel width w from 1 to kPanel.
template <typename F>
LEMAN_INLINE void by_width(int w, F&& f) {
  static_assert(kPanel == 4, "one case per width");
  switch (w) {
    case 4: f(std::integral_constant<int, 4>()); break;
    case 3: f(std::integral_constant<int, 3>()); break;
    case 2: f(std::integral_constant<int, 2>()); break;
    default: f(std::integral_constant<int, 1>()); break;
  }
}

// The forward sweep's triangle of a supernode of k columns (values tri, column by column),
// columns c0 to c0 + W - 1.
template <int W>
LEMAN_INLINE void triangle_forward(const Factor* tri, int k, int c0, Row4* y) {
  ptrdiff_t at[W];  // column c0 + c's entry in row c2 is tri[at[c] + c2]
  for (int c = 0; c < W; ++c) {
    const ptrdiff_t j = c0 + c;
    at[c] = j * k - j * (j + 1) / 2 - j - 1;
  }
  for (int c = 0; c < W; ++c)
    for (int c2 = c0 + c + 1; c2 < c0 + W; ++c2) y[c2] -= double(tri[at[c] + c2]) * y[c0 + c];
  Row4 b[W];
  for (int c = 0; c < W; ++c) b[c] = y[c0 + c];
  for (int c2 = c0 + W; c2 < k; ++c2) {
    Row4 a = double(tri[at[0] + c2]) * b[0];
    for (int c = 1; c < W; ++c) a += double(tri[at[c] + c2]) * b[c];
    y[c2] -= a;
  }
}

// The backward sweep's triangle of a supernode of k columns, columns c0 to c0 + W - 1: each
// column -= its entries times the rows below the four (two sums each, over alternate rows),
// then the four among themselves from the last up.
template <int W>
LEMAN_INLINE void triangle_backward(const Factor* tri, int k, int c0, Row4* y) {
  ptrdiff_t at[W];  // column c0 + c's entry in row c2 is tri[at[c] + c2]
  for (int c = 0; c < W; ++c) {
    const ptrdiff_t j = c0 + c;
    at[c] = j * k - j * (j + 1) / 2 - j - 1;
  }
  Row4 a[2][W];
  for (int c = 0; c < W; ++c) a[0][c] = a[1][c] = splat(0);
  int c2 = c0 + W;
  for (; c2 + 2 <= k; c2 += 2)
    for (int u = 0; u < 2; ++u) {
      const Row4 b = y[c2 + u];
      for (int c = 0; c < W; ++c) a[u][c] += double(tri[at[c] + c2 + u]) * b;
    }
  if (c2 < k)
    for (int c = 0; c < W; ++c) a[0][c] += double(tri[at[c] + c2]) * y[c2];
  for (int c = 0; c < W; ++c) y[c0 + c] -= a[0][c] + a[1][c];
  for (int c = W - 1; c >= 0; --c)
    for (int c3 = c0 + W - 1; c3 > c0 + c; --c3) y[c0 + c] -= double(tri[at[c] + c3]) * y[c3];
}

// Four rows of the work array (x, y, z, unused each) as x of the four, y of the four, z of the
// four, and back.
LEMAN_INLINE void rows_to_coordinates(Row4 q0, Row4 q1, Row4 q2, Row4 q3, Row4& x, Row4& y, Row4& z) {
  const Row4 lo01 = __builtin_shufflevector(q0, q1, 0, 4, 2, 6), lo23 = __builtin_shufflevector(q2, q3, 0, 4, 2, 6);
  const Row4 hi01 = __builtin_shufflevector(q0, q1, 1, 5, 3, 7), hi23 = __builtin_shufflevector(q2, q3, 1, 5, 3, 7);
  x = __builtin_shufflevector(lo01, lo23, 0, 1, 4, 5);
  y = __builtin_shufflevector(hi01, hi23, 0, 1, 4, 5);
  z = __builtin_shufflevector(lo01, lo23, 2, 3, 6, 7);
}
LEMAN_INLINE void coordinates_to_rows(Row4 x, Row4 y, Row4 z, Row4 q[4]) {
  const Row4 zero = splat(0);
  const Row4 xy_lo = __builtin_shufflevector(x, y, 0, 4, 2, 6), xy_hi = __builtin_shufflevector(x, y, 1, 5, 3, 7);
  const Row4 z0_lo = __builtin_shufflevector(z, zero, 0, 4, 2, 6), z0_hi = __builtin_shufflevector(z, zero, 1, 5, 3, 7);
  q[0] = __builtin_shufflevector(xy_lo, z0_lo, 0, 1, 4, 5);
  q[1] = __builtin_shufflevector(xy_hi, z0_hi, 0, 1, 4, 5);
  q[2] = __builtin_shufflevector(xy_lo, z0_lo, 2, 3, 6, 7);
  q[3] = __builtin_shufflevector(xy_hi, z0_hi, 2, 3, 6, 7);
}

struct Sweep {
  const int *first, *width, *row_start, *row;  // row: targets (forward) or rows (backward)
  const size_t* value_start;
  const Factor* value;
  size_t supernodes;
  double* work;
  double* scratch;  // three coordinates of `stride` doubles each
  size_t stride;
};

// Forward sweep (L y = b) over a part's supernodes in order: the triangle, then each panel with
// its columns' values held in registers, then each row below updated once.
LEMAN_INLINE void forward_body(const Sweep& p) {
  Row4* x = reinterpret_cast<Row4*>(p.work);
  double *tx = p.scratch, *ty = tx + p.stride, *tz = ty + p.stride;
  for (size_t s = 0; s < p.supernodes; ++s) {
    const int k = p.width[s], m = p.row_start[s + 1] - p.row_start[s];
    Row4* y = x + p.first[s];
    const Factor* v = p.value + p.value_start[s];
    // The triangle, four columns at a time: their own small triangle, then each row below them
    // updated once by all four (column c's entry in row c2 is v[c k - c (c + 1) / 2 + c2 - c - 1]).
    for (int c0 = 0; c0 < k; c0 += kPanel) {
      by_width(std::min(kPanel, k - c0), [&](auto w) __attribute__((always_inline)) {
        triangle_forward<decltype(w)::value>(v, k, c0, y);
      });
    }
    v += size_t(k) * size_t(k - 1) / 2;
    if (m == 0) continue;
    const int groups = (m + 3) / 4;
    for (int c = 0; c < k; c += kPanel) {
      const int panel = std::min(kPanel, k - c);
      by_width(panel, [&](auto w) __attribute__((always_inline)) {
        if (c == 0)
          panel_forward<decltype(w)::value, true>(v, y + c, groups, tx, ty, tz);
        else
          panel_forward<decltype(w)::value, false>(v, y + c, groups, tx, ty, tz);
      });
      v += size_t(4 * groups) * size_t(panel);
    }
    const int* to = p.row + p.row_start[s];
    int r = 0;
    for (; r + 4 <= m; r += 4) {
      Row4 q[4];
      coordinates_to_rows(load4(tx + r), load4(ty + r), load4(tz + r), q);
      for (int i = 0; i < 4; ++i) x[to[r + i]] -= q[i];
    }
    for (; r < m; ++r) x[to[r]] -= Row4{tx[r], ty[r], tz[r], 0};
  }
}

// Backward sweep (L^T y = z), supernodes last first: the rows below (final already) gathered
// once, each panel's column sums over them, then the triangle from its last column up.
LEMAN_INLINE void backward_body(const Sweep& p) {
  Row4* x = reinterpret_cast<Row4*>(p.work);
  double *zx = p.scratch, *zy = zx + p.stride, *zz = zy + p.stride;
  for (size_t s = p.supernodes; s-- > 0;) {
    const int k = p.width[s], m = p.row_start[s + 1] - p.row_start[s];
    Row4* y = x + p.first[s];
    const Factor* tri = p.value + p.value_start[s];
    const Factor* v = tri + size_t(k) * size_t(k - 1) / 2;
    if (m > 0) {
      const int* from = p.row + p.row_start[s];
      const int groups = (m + 3) / 4;
      int r = 0;
      for (; r + 4 <= m; r += 4) {
        Row4 cx, cy, cz;
        rows_to_coordinates(x[from[r]], x[from[r + 1]], x[from[r + 2]], x[from[r + 3]], cx, cy, cz);
        store4(zx + r, cx);
        store4(zy + r, cy);
        store4(zz + r, cz);
      }
      for (; r < m; ++r) {
        const Row4 q = x[from[r]];
        zx[r] = q[0];
        zy[r] = q[1];
        zz[r] = q[2];
      }
      for (int r = m; r < 4 * groups; ++r) zx[r] = zy[r] = zz[r] = 0;  // times the padding's zeros
      for (int c = 0; c < k; c += kPanel) {
        const int panel = std::min(kPanel, k - c);
        by_width(panel, [&](auto w) __attribute__((always_inline)) {
          panel_backward<decltype(w)::value>(v, zx, zy, zz, groups, y + c);
        });
        v += size_t(4 * groups) * size_t(panel);
      }
    }
    // The triangle, four columns at a time from the last: the rows below them (final already)
    // taken once for all four, then their own small triangle.
    for (int c0 = ((k - 1) / kPanel) * kPanel; c0 >= 0; c0 -= kPanel) {
      by_width(std::min(kPanel, k - c0), [&](auto w) __attribute__((always_inline)) {
        triangle_backward<decltype(w)::value>(tri, k, c0, y);
      });
    }
  }
}

// The sweeps compiled for the x86-64 baseline and, where the processor has them, for AVX2 with
// fused multiply-adds (chosen once at load time). The two round differently: each is
// deterministic, on any thread count, but they do not agree bit for bit with each other.
void sweep_forward_base(const Sweep& p) { forward_body(p); }
void sweep_backward_base(const Sweep& p) { backward_body(p); }
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
__attribute__((target("avx2,fma"))) void sweep_forward_fma(const Sweep& p) { forward_body(p); }
__attribute__((target("avx2,fma"))) void sweep_backward_fma(const Sweep& p) { backward_body(p); }
#else
void sweep_forward_fma(const Sweep& p) { forward_body(p); }
void sweep_backward_fma(const Sweep& p) { backward_body(p); }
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
    for (const int j : p.column) {
      const long i = original_[size_t(j)];
      const double* y = w + 4 * size_t(j);
      for (int c = 0; c < 3; ++c) {
        most = std::max(most, std::abs(y[c]));
        x(i, c) = add ? x(i, c) + y[c] : y[c];
      }
    }
    return most;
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
  return std::max(most[0], std::max(most[1], most[2]));
}

}  // namespace leman::model
