// The triangular sweeps' kernels (sparse_solve.cpp): included there twice, into namespaces
// `base` and `fma`, the second compiled for AVX2 with fused multiply-adds. Every function
// here is inlined into the sweep functions of its namespace; compiling the whole of it for the
// processor (not only the outer functions) lets the compiler use that processor's vector
// instructions for the generic vector code, and lets the AVX version use AVX intrinsics
// (LEMAN_SWEEPS_AVX). The AVX version is included a second time for a factor stored in half
// precision (LEMAN_SWEEPS_HALF: F16C converts eight entries to floats in one instruction).
//
// A supernode is swept in single precision, coordinate by coordinate: its own columns' values
// (x of each, then y, then z) in the part's `own` scratch and the rows below it in `scratch`.
// The work array's rows stay in double precision.

LEMAN_INLINE void store4(double* p, Row4 v) { *reinterpret_cast<Row4*>(p) = v; }
// Four floats widened: AVX has one instruction for it, which the compiler does not choose for
// the generic conversion.
LEMAN_INLINE Row4 widen4(const float* p) {
#if defined(LEMAN_SWEEPS_AVX)
  return Row4(_mm256_cvtps_pd(_mm_loadu_ps(p)));
#else
  return __builtin_convertvector(*reinterpret_cast<const Factor4*>(p), Row4);
#endif
}
// Four doubles rounded to single precision.
LEMAN_INLINE Factor4 narrow4(Row4 a) {
#if defined(LEMAN_SWEEPS_AVX)
  return Factor4(_mm256_cvtpd_ps(__m256d(a)));
#else
  return __builtin_convertvector(a, Factor4);
#endif
}
// Vectors of floats from and to memory with no alignment assumed (a template argument loses
// the vector types' aligned(4), so these copy instead of casting the pointer).
template <typename V>
LEMAN_INLINE V load_lanes(const float* p) {
  V v;
  __builtin_memcpy(&v, p, sizeof(V));
  return v;
}
template <typename V>
LEMAN_INLINE void store_lanes(float* p, V v) { __builtin_memcpy(p, &v, sizeof(V)); }
template <typename V>
LEMAN_INLINE V splat_lanes(float a) { return V{} + a; }
LEMAN_INLINE float sum_lanes(Factor4 a) { return (a[0] + a[1]) + (a[2] + a[3]); }
LEMAN_INLINE float sum_lanes(Factor8 a) {
  return sum_lanes(Factor4(__builtin_shufflevector(a, a, 0, 1, 2, 3) + __builtin_shufflevector(a, a, 4, 5, 6, 7)));
}

// The factor's entries as stored (Entry) and eight, four or one of them as floats.
#if defined(LEMAN_SWEEPS_HALF)
using Entry = std::uint16_t;
LEMAN_INLINE Factor8 entries8(const Entry* p) {
  return Factor8(_mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))));
}
LEMAN_INLINE Factor4 entries4(const Entry* p) {
  return Factor4(_mm_cvtph_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p))));
}
LEMAN_INLINE float entry1(const Entry* p) { return _cvtsh_ss(*p); }
#else
using Entry = Factor;
LEMAN_INLINE Factor8 entries8(const Entry* p) { return load_lanes<Factor8>(p); }
LEMAN_INLINE Factor4 entries4(const Entry* p) { return load_lanes<Factor4>(p); }
LEMAN_INLINE float entry1(const Entry* p) { return *p; }
#endif

// Three coordinate arrays (x, y, z of the same rows).
struct Coords {
  float *x, *y, *z;
  Coords at(int r) const { return {x + r, y + r, z + r}; }
};

// t += `count` groups of N rows of a panel times its W columns' values b (t = instead, kSet).
// Returns the panel's values after the groups.
template <typename V, int N, int W, bool kSet>
LEMAN_INLINE const Entry* panel_times(const Entry* v, const float* bx, const float* by, const float* bz, int count,
                                       Coords t) {
  V sx[W], sy[W], sz[W];
  for (int c = 0; c < W; ++c) {
    sx[c] = splat_lanes<V>(bx[c]);
    sy[c] = splat_lanes<V>(by[c]);
    sz[c] = splat_lanes<V>(bz[c]);
  }
  for (int g = 0; g < N * count; g += N, v += N * W) {
    V ax = {}, ay = {}, az = {};
    if (!kSet) {
      ax = load_lanes<V>(t.x + g);
      ay = load_lanes<V>(t.y + g);
      az = load_lanes<V>(t.z + g);
    }
    for (int c = 0; c < W; ++c) {
      V l;
      if constexpr (N == 8)
        l = entries8(v + N * c);
      else
        l = entries4(v + N * c);
      ax += l * sx[c];
      ay += l * sy[c];
      az += l * sz[c];
    }
    store_lanes(t.x + g, ax);
    store_lanes(t.y + g, ay);
    store_lanes(t.z + g, az);
  }
  return v;
}

// t (the panel's rows, grouped) += the panel times b (kSet: t = ...); kMinus: -= instead.
template <int W, bool kSet, bool kMinus>
LEMAN_INLINE void panel_forward(const Entry* v, Coords b, RowGroups groups, Coords t) {
  float bx[W], by[W], bz[W];
  for (int c = 0; c < W; ++c) {
    bx[c] = kMinus ? -b.x[c] : b.x[c];
    by[c] = kMinus ? -b.y[c] : b.y[c];
    bz[c] = kMinus ? -b.z[c] : b.z[c];
  }
  v = panel_times<Factor8, 8, W, kSet>(v, bx, by, bz, groups.eights, t);
  if (groups.fours) panel_times<Factor4, 4, W, kSet>(v, bx, by, bz, 1, t.at(8 * groups.eights));
}

// b (the panel's W columns) -= the panel's columns times z (its rows, grouped). Narrow panels
// keep U sets of sums over alternate groups (added at the end), so that their few chains of
// dependent adds do not wait on each other's latency.
template <int W>
LEMAN_INLINE void panel_backward(const Entry* v, Coords z, RowGroups groups, Coords b) {
  constexpr int U = W == 1 ? 4 : W == 2 ? 2 : 1;
  Factor8 ax[U][W], ay[U][W], az[U][W];
  for (int u = 0; u < U; ++u)
    for (int c = 0; c < W; ++c) ax[u][c] = ay[u][c] = az[u][c] = Factor8{};
  // Group g of the panel into sum set u.
  const auto one = [&](int g, int u) __attribute__((always_inline)) {
    const Factor8 x = load_lanes<Factor8>(z.x + 8 * g), y = load_lanes<Factor8>(z.y + 8 * g),
                  zz = load_lanes<Factor8>(z.z + 8 * g);
    const Entry* l = v + size_t(8 * W) * size_t(g);
    for (int c = 0; c < W; ++c) {
      const Factor8 lc = entries8(l + 8 * c);
      ax[u][c] += lc * x;
      ay[u][c] += lc * y;
      az[u][c] += lc * zz;
    }
  };
  const int n = groups.eights;
  int g = 0;
  for (; g + U <= n; g += U)
    for (int u = 0; u < U; ++u) one(g + u, u);
  for (int u = 0; g + u < n; ++u) one(g + u, u);
  for (int u = 1; u < U; ++u)
    for (int c = 0; c < W; ++c) {
      ax[0][c] += ax[u][c];
      ay[0][c] += ay[u][c];
      az[0][c] += az[u][c];
    }
  float sx[W], sy[W], sz[W];
  for (int c = 0; c < W; ++c) {
    sx[c] = sum_lanes(ax[0][c]);
    sy[c] = sum_lanes(ay[0][c]);
    sz[c] = sum_lanes(az[0][c]);
  }
  if (groups.fours) {
    const int at = 8 * n;
    const Factor4 x = load_lanes<Factor4>(z.x + at), y = load_lanes<Factor4>(z.y + at), zz = load_lanes<Factor4>(z.z + at);
    const Entry* l = v + size_t(8 * W) * size_t(n);
    for (int c = 0; c < W; ++c) {
      const Factor4 lc = entries4(l + 4 * c);
      sx[c] += sum_lanes(Factor4(lc * x));
      sy[c] += sum_lanes(Factor4(lc * y));
      sz[c] += sum_lanes(Factor4(lc * zz));
    }
  }
  for (int c = 0; c < W; ++c) {
    b.x[c] -= sx[c];
    b.y[c] -= sy[c];
    b.z[c] -= sz[c];
  }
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

// Entries of the triangle's part for columns c0 to c0 + W - 1 of a supernode of k columns (see
// sparse_solve.cpp, kPanel): their own small triangle, then the rows below them in the
// supernode, grouped.
LEMAN_INLINE size_t triangle_part_size(int k, int c0) {
  const int w = std::min(kPanel, k - c0);
  return size_t(w * (w - 1) / 2) + size_t(w) * size_t(row_groups(k - c0 - w).padded());
}

// Forward sweep of a supernode's triangle (L_ss y_s = y_s) on its own columns o, four at a
// time: their small triangle, then the rows below them in the supernode, once for all four.
// Returns the values after the triangle.
LEMAN_INLINE const Entry* triangle_forward(const Entry* v, int k, Coords o) {
  for (int c0 = 0; c0 < k; c0 += kPanel) {
    const int w = std::min(kPanel, k - c0);
    for (int c = 0; c < w; ++c)  // column c0 + c's entries in rows c0 + c + 1 to c0 + w - 1
      for (int r = c + 1; r < w; ++r, ++v) {
        const float l = entry1(v);
        o.x[c0 + r] -= l * o.x[c0 + c];
        o.y[c0 + r] -= l * o.y[c0 + c];
        o.z[c0 + r] -= l * o.z[c0 + c];
      }
    const RowGroups rest = row_groups(k - c0 - w);
    by_width(w, [&](auto width) __attribute__((always_inline)) {
      panel_forward<decltype(width)::value, false, true>(v, o.at(c0), rest, o.at(c0 + w));
    });
    v += size_t(w) * size_t(rest.padded());
  }
  return v;
}

// Backward sweep of a supernode's triangle (L_ss^T y_s = y_s), from its last four columns up:
// each four -= their rows below in the supernode (final already) times their values there, then
// their small triangle from the last column up. `end`: the values after the triangle.
LEMAN_INLINE void triangle_backward(const Entry* end, int k, Coords o) {
  const Entry* v = end;
  for (int c0 = ((k - 1) / kPanel) * kPanel; c0 >= 0; c0 -= kPanel) {
    const int w = std::min(kPanel, k - c0);
    v -= triangle_part_size(k, c0);
    const Entry* tri = v;
    const RowGroups rest = row_groups(k - c0 - w);
    by_width(w, [&](auto width) __attribute__((always_inline)) {
      panel_backward<decltype(width)::value>(tri + w * (w - 1) / 2, o.at(c0 + w), rest, o.at(c0));
    });
    // The small triangle: column c's entry in row r (c < r < w) at tri[c w - c (c + 1) / 2 + r - c - 1].
    for (int c = w - 2; c >= 0; --c)
      for (int r = w - 1; r > c; --r) {
        const float l = entry1(tri + (c * w - c * (c + 1) / 2 + r - c - 1));
        o.x[c0 + c] -= l * o.x[c0 + r];
        o.y[c0 + c] -= l * o.y[c0 + r];
        o.z[c0 + c] -= l * o.z[c0 + r];
      }
  }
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
  const Row4 zero = {0, 0, 0, 0};
  const Row4 xy_lo = __builtin_shufflevector(x, y, 0, 4, 2, 6), xy_hi = __builtin_shufflevector(x, y, 1, 5, 3, 7);
  const Row4 z0_lo = __builtin_shufflevector(z, zero, 0, 4, 2, 6), z0_hi = __builtin_shufflevector(z, zero, 1, 5, 3, 7);
  q[0] = __builtin_shufflevector(xy_lo, z0_lo, 0, 1, 4, 5);
  q[1] = __builtin_shufflevector(xy_hi, z0_hi, 0, 1, 4, 5);
  q[2] = __builtin_shufflevector(xy_lo, z0_lo, 2, 3, 6, 7);
  q[3] = __builtin_shufflevector(xy_hi, z0_hi, 2, 3, 6, 7);
}

// Rows at(0) to at(m - 1) of the work array into coordinates t, in single precision, and the
// grouping's padding after them, up to `padded`, zeroed (it meets the panels' padding zeros,
// and 0 times garbage need not be 0).
template <typename At>
LEMAN_INLINE void gather(const Row4* x, At at, int m, int padded, Coords t) {
  int r = 0;
  for (; r + 4 <= m; r += 4) {
    Row4 cx, cy, cz;
    rows_to_coordinates(x[at(r)], x[at(r + 1)], x[at(r + 2)], x[at(r + 3)], cx, cy, cz);
    store_lanes(t.x + r, narrow4(cx));
    store_lanes(t.y + r, narrow4(cy));
    store_lanes(t.z + r, narrow4(cz));
  }
  for (; r < m; ++r) {
    const Row4 q = x[at(r)];
    t.x[r] = float(q[0]);
    t.y[r] = float(q[1]);
    t.z[r] = float(q[2]);
  }
  for (; r < padded; ++r) t.x[r] = t.y[r] = t.z[r] = 0;
}

// A supernode's k own (consecutive) rows y into o (the triangle's grouping pads up to 7 rows),
// and back (widened; the rows' fourth entries set to 0).
LEMAN_INLINE void gather_own(const Row4* y, int k, Coords o) {
  gather(y, [](int c) __attribute__((always_inline)) { return c; }, k, k + 8, o);
}
LEMAN_INLINE void store_own(Coords o, int k, Row4* y) {
  int c = 0;
  for (; c + 4 <= k; c += 4) coordinates_to_rows(widen4(o.x + c), widen4(o.y + c), widen4(o.z + c), y + c);
  for (; c < k; ++c) y[c] = Row4{double(o.x[c]), double(o.y[c]), double(o.z[c]), 0};
}

// Forward sweep (L y = b) over a part's supernodes in order: the triangle on the supernode's own
// columns, then the block times them into the rows below, each of those updated once.
LEMAN_INLINE void forward_body(const Sweep& p) {
  Row4* x = reinterpret_cast<Row4*>(p.work);
  const Coords t{p.scratch, p.scratch + p.stride, p.scratch + 2 * p.stride};
  const Coords o{p.own, p.own + p.own_stride, p.own + 2 * p.own_stride};
  for (size_t s = 0; s < p.supernodes; ++s) {
    const int k = p.width[s], m = p.row_start[s + 1] - p.row_start[s];
    Row4* y = x + p.first[s];
    const Entry* v = static_cast<const Entry*>(p.value) + p.value_start[s];
    gather_own(y, k, o);
    v = triangle_forward(v, k, o);
    store_own(o, k, y);
    if (m == 0) continue;
    const RowGroups groups = row_groups(m);
    for (int c = 0; c < k; c += kPanel) {
      const int panel = std::min(kPanel, k - c);
      by_width(panel, [&](auto w) __attribute__((always_inline)) {
        if (c == 0)
          panel_forward<decltype(w)::value, true, false>(v, o.at(c), groups, t);
        else
          panel_forward<decltype(w)::value, false, false>(v, o.at(c), groups, t);
      });
      v += size_t(groups.padded()) * size_t(panel);
    }
    const int* to = p.row + p.row_start[s];
    int r = 0;
    for (; r + 4 <= m; r += 4) {
      Row4 q[4];
      coordinates_to_rows(widen4(t.x + r), widen4(t.y + r), widen4(t.z + r), q);
      for (int i = 0; i < 4; ++i) x[to[r + i]] -= q[i];
    }
    for (; r < m; ++r) x[to[r]] -= Row4{double(t.x[r]), double(t.y[r]), double(t.z[r]), 0};
  }
}

// Backward sweep (L^T y = z), supernodes last first: the rows below (final already) gathered
// once, each panel's column sums over them, then the triangle from its last column up.
LEMAN_INLINE void backward_body(const Sweep& p) {
  Row4* x = reinterpret_cast<Row4*>(p.work);
  const Coords z{p.scratch, p.scratch + p.stride, p.scratch + 2 * p.stride};
  const Coords o{p.own, p.own + p.own_stride, p.own + 2 * p.own_stride};
  for (size_t s = p.supernodes; s-- > 0;) {
    const int k = p.width[s], m = p.row_start[s + 1] - p.row_start[s];
    Row4* y = x + p.first[s];
    const Entry* v = static_cast<const Entry*>(p.value) + p.value_start[s];
    for (int c0 = 0; c0 < k; c0 += kPanel) v += triangle_part_size(k, c0);
    const Entry* triangle_end = v;
    gather_own(y, k, o);
    if (m > 0) {
      const RowGroups groups = row_groups(m);
      const int* from = p.row + p.row_start[s];
      gather(x, [from](int r) __attribute__((always_inline)) { return from[r]; }, m, groups.padded(), z);
      for (int c = 0; c < k; c += kPanel) {
        const int panel = std::min(kPanel, k - c);
        by_width(panel, [&](auto w) __attribute__((always_inline)) {
          panel_backward<decltype(w)::value>(v, z, groups, o.at(c));
        });
        v += size_t(groups.padded()) * size_t(panel);
      }
    }
    triangle_backward(triangle_end, k, o);
    store_own(o, k, y);
  }
}
