// The triangular sweeps' kernels (sparse_solve.cpp): included there twice, into namespaces
// `base` and `fma`, the second compiled for AVX2 with fused multiply-adds. Every function
// here is inlined into the sweep functions of its namespace; compiling the whole of it for the
// processor (not only the outer functions) lets the compiler use that processor's vector
// instructions for the generic vector code, and lets the AVX version use AVX intrinsics
// (LEMAN_SWEEPS_AVX).

LEMAN_INLINE Row4 load4(const double* p) { return *reinterpret_cast<const Row4*>(p); }
// Four factor entries (stored in single precision), widened: AVX has one instruction for it,
// which the compiler does not choose for the generic conversion.
LEMAN_INLINE Row4 load4(const Factor* p) {
#if defined(LEMAN_SWEEPS_AVX)
  return Row4(_mm256_cvtps_pd(_mm_loadu_ps(p)));
#else
  return __builtin_convertvector(*reinterpret_cast<const Factor4*>(p), Row4);
#endif
}
LEMAN_INLINE void store4(double* p, Row4 v) { *reinterpret_cast<Row4*>(p) = v; }
LEMAN_INLINE Row4 splat(double a) { return Row4{a, a, a, a}; }
LEMAN_INLINE double sum4(Row4 a) { return (a[0] + a[1]) + (a[2] + a[3]); }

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
