// The CGAL translation unit of self_intersections.h and alpha_wrap.h: one file, because CGAL's
// templates are slow to compile (remesh.cpp is the other one).
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/alpha_wrap_3.h>
#include <CGAL/box_intersection_d.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <string>
#include <thread>
#include <vector>

#include "core/error.h"
#include "mesh/alpha_wrap.h"
#include "mesh/self_intersections.h"

namespace leman::mesh {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Segment = Kernel::Segment_3;
using Triangle = Kernel::Triangle_3;

// ---------------------------------------------------------------------------------------------
// Input checks, shared by both services.

void check_indices(const Triangles& f, long vertex_count, const char* what) {
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k)
      if (f(t, k) < 0 || f(t, k) >= vertex_count)
        throw Error(std::string(what) + ": triangle " + std::to_string(t) + " has vertex index " +
                    std::to_string(f(t, k)) + ", outside [0, " + std::to_string(vertex_count) +
                    ")");
}

void check_finite_vertex(const Positions& v, long i, const char* what) {
  if (!v.row(i).allFinite())
    throw Error(std::string(what) + ": vertex " + std::to_string(i) +
                " has a non-finite coordinate (NaN or infinity)");
}

void check_finite(const Positions& v, const char* what) {
  if (v.allFinite()) return;
  for (long i = 0; i < v.rows(); ++i) check_finite_vertex(v, i, what);
}

std::vector<Point> to_points(const Positions& v) {
  std::vector<Point> p;
  p.reserve(size_t(v.rows()));
  for (long i = 0; i < v.rows(); ++i) p.emplace_back(v(i, 0), v(i, 1), v(i, 2));
  return p;
}

// ---------------------------------------------------------------------------------------------
// Exact triangle-pair tests. A triangle with exactly collinear corners has no plane, and CGAL's
// triangle predicates require one: it is tested as the segment between its two extreme corners
// (for collinear points the lexicographic minimum and maximum, an exact choice) or as a point.

enum class Shape { triangle, segment, point };

struct Face {
  std::array<int, 3> corner{};  // vertex indices as given
  Shape shape = Shape::triangle;
  std::array<int, 2> ends{};  // a segment's two ends, a point's vertex (twice)
};

Face classify(const std::vector<Point>& p, const Triangles& f, long t) {
  Face face;
  face.corner = {f(t, 0), f(t, 1), f(t, 2)};
  const auto& c = face.corner;
  if (!CGAL::collinear(p[size_t(c[0])], p[size_t(c[1])], p[size_t(c[2])])) return face;
  auto less = [&](int i, int j) {
    return CGAL::compare_xyz(p[size_t(i)], p[size_t(j)]) == CGAL::SMALLER;
  };
  face.ends = {std::min({c[0], c[1], c[2]}, less), std::max({c[0], c[1], c[2]}, less)};
  face.shape = p[size_t(face.ends[0])] == p[size_t(face.ends[1])] ? Shape::point : Shape::segment;
  return face;
}

struct Geometry {
  const std::vector<Point>& p;
  const Point& at(int i) const { return p[size_t(i)]; }
  Triangle triangle(const Face& f) const {
    return {at(f.corner[0]), at(f.corner[1]), at(f.corner[2])};
  }
  Segment segment(const Face& f) const { return {at(f.ends[0]), at(f.ends[1])}; }
  const Point& point(const Face& f) const { return at(f.ends[0]); }
};

// Whether the closed point sets of two faces meet (no regard to shared vertices).
bool faces_meet(const Geometry& g, const Face& a, const Face& b) {
  if (int(a.shape) > int(b.shape)) return faces_meet(g, b, a);
  switch (a.shape) {
    case Shape::triangle:
      switch (b.shape) {
        case Shape::triangle:
          return CGAL::do_intersect(g.triangle(a), g.triangle(b));
        case Shape::segment:
          return CGAL::do_intersect(g.triangle(a), g.segment(b));
        case Shape::point:
          return CGAL::do_intersect(g.triangle(a), g.point(b));
      }
      break;
    case Shape::segment:
      if (b.shape == Shape::segment) return CGAL::do_intersect(g.segment(a), g.segment(b));
      return g.segment(a).has_on(g.point(b));
    case Shape::point:
      return g.point(a) == g.point(b);
  }
  return false;
}

bool contains(const std::array<int, 3>& corners, int v) {
  return corners[0] == v || corners[1] == v || corners[2] == v;
}

// The position (0-2) of the first corner of `a` that `b` does not have, or of the first it has.
int first_corner(const Face& a, const Face& b, bool shared) {
  for (int k = 0; k < 3; ++k)
    if (contains(b.corner, a.corner[size_t(k)]) == shared) return k;
  return 0;
}

// CGAL's rule for faces that share corners (Polygon_mesh_processing::self_intersections):
// sharing an edge they intersect only when coplanar and on the same side of it (folded onto each
// other); sharing one vertex, when an edge opposite it meets the other triangle (the meeting set
// is convex and holds the shared vertex, so if it holds another point it reaches an opposite edge).
bool faces_intersect(const Geometry& g, const Face& a, const Face& b) {
  int shared = 0;
  for (int v : a.corner) shared += contains(b.corner, v);
  if (shared == 0) return faces_meet(g, a, b);
  if (a.shape != Shape::triangle || b.shape != Shape::triangle || shared >= 3) return true;
  const auto corner = [&](const Face& f, int k) -> const Point& {
    return g.at(f.corner[size_t(k % 3)]);
  };
  if (shared == 2) {
    const int ka = first_corner(a, b, false), kb = first_corner(b, a, false);
    const Point &e0 = corner(a, ka + 1), &e1 = corner(a, ka + 2), &pa = corner(a, ka),
                &pb = corner(b, kb);
    return CGAL::coplanar(e0, e1, pa, pb) &&
           CGAL::coplanar_orientation(e0, e1, pa, pb) == CGAL::POSITIVE;
  }
  const int ka = first_corner(a, b, true), kb = first_corner(b, a, true);
  return CGAL::do_intersect(g.triangle(a), Segment(corner(b, kb + 1), corner(b, kb + 2))) ||
         CGAL::do_intersect(g.triangle(b), Segment(corner(a, ka + 1), corner(a, ka + 2)));
}

bool share_a_vertex(const Triangles& f, int ta, int tb) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (f(ta, i) == f(tb, j)) return true;
  return false;
}

// Box_intersection_d's segment tree switches to a quadratic scan below this many boxes; 500-2000
// measured fastest on 8k- and 130k-triangle meshes (its default, 10, is twice as slow).
constexpr std::ptrdiff_t kBoxCutoff = 1000;

}  // namespace

namespace {

using Box =
    CGAL::Box_intersection_d::Box_with_info_d<double, 3, int,
                                              CGAL::Box_intersection_d::ID_FROM_BOX_ADDRESS>;

// Slabs across the longest axis of the boxes, cut at quantiles of the box centres so each holds
// about as many. A box goes into every slab it spans; a pair of boxes overlapping on that axis is
// kept only by the slab holding the lower end of the overlap (the larger of the two minima), so
// each is found once.
struct Slabs {
  int axis = 0;
  std::vector<double> cuts;  // ascending; slab s spans (cuts[s - 1], cuts[s]]
  int of(double x) const {
    return int(std::lower_bound(cuts.begin(), cuts.end(), x) - cuts.begin());
  }
  int owner(const Box& a, const Box& b) const {
    return of(std::max(a.min_coord(axis), b.min_coord(axis)));
  }
};

Slabs make_slabs(const std::vector<Box>& boxes, int count) {
  CGAL::Bbox_3 all;
  for (const Box& b : boxes) all += b.bbox();
  Slabs slabs;
  for (int d = 1; d < 3; ++d)
    if (all.max(d) - all.min(d) > all.max(slabs.axis) - all.min(slabs.axis)) slabs.axis = d;
  std::vector<double> centre;
  centre.reserve(boxes.size());
  for (const Box& b : boxes) centre.push_back(b.min_coord(slabs.axis) + b.max_coord(slabs.axis));
  for (int s = 1; s < count; ++s) {
    auto at = centre.begin() + long(centre.size() * size_t(s) / size_t(count));
    std::nth_element(centre.begin(), at, centre.end());
    slabs.cuts.push_back(*at / 2);
  }
  std::sort(slabs.cuts.begin(), slabs.cuts.end());
  return slabs;
}

int thread_count(int wanted, size_t triangles) {
  if (triangles < 4000) return 1;  // about 2 ms of work: not worth starting threads
  if (wanted > 0) return std::min(wanted, 64);
  return int(std::clamp(std::thread::hardware_concurrency(), 1u, 8u));
}

}  // namespace

SelfIntersections find_self_intersections(const Positions& vertices, const Triangles& triangles,
                                          const SelfIntersectionOptions& options) {
  const char* what = "self-intersections";
  check_indices(triangles, vertices.rows(), what);
  check_finite(vertices, what);
  check(options.threads >= 0, "self-intersections: threads must be 0 (automatic) or more");
  const std::vector<Point> p = to_points(vertices);
  const Geometry g{p};
  SelfIntersections out;
  std::vector<Face> faces;
  faces.reserve(size_t(triangles.rows()));
  for (long t = 0; t < triangles.rows(); ++t) {
    faces.push_back(classify(p, triangles, t));
    if (faces.back().shape != Shape::triangle) out.degenerate.push_back(int(t));
  }
  // Broad phase: CGAL's box intersection (Zomorodian & Edelsbrunner's streamed segment tree) on
  // closed boxes, so touching triangles are candidates. The boxes are exact: a point's bbox in
  // this kernel is its coordinates.
  std::vector<Box> boxes;
  boxes.reserve(faces.size());
  for (long t = 0; t < triangles.rows(); ++t)
    boxes.emplace_back(p[size_t(triangles(t, 0))].bbox() + p[size_t(triangles(t, 1))].bbox() +
                           p[size_t(triangles(t, 2))].bbox(),
                       int(t));
  // In parallel, one slab per thread. CGAL's own Parallel_tag (TBB) works with Debian's CGAL 5.5
  // but was 1.3-1.6 x slower than one thread on two cores: it copies the boxes four times to
  // split the work sixteen ways. Slabs gave 1.7-2.2 x on two idle cores.
  const int threads = thread_count(options.threads, boxes.size());
  const Slabs slabs = make_slabs(boxes, threads);
  std::vector<std::vector<const Box*>> in_slab(static_cast<size_t>(threads));
  for (const Box& b : boxes)
    for (int s = slabs.of(b.min_coord(slabs.axis)); s <= slabs.of(b.max_coord(slabs.axis)); ++s)
      in_slab[size_t(s)].push_back(&b);
  std::vector<std::vector<TrianglePair>> found(static_cast<size_t>(threads));
  auto sweep = [&](int s) {
    auto narrow = [&](const Box* a, const Box* b) {
      const int ta = a->info(), tb = b->info();
      if (share_a_vertex(triangles, ta, tb)) return;
      if (threads > 1 && slabs.owner(*a, *b) != s) return;
      if (faces_meet(g, faces[size_t(ta)], faces[size_t(tb)]))
        found[size_t(s)].emplace_back(std::min(ta, tb), std::max(ta, tb));
    };
    auto& list = in_slab[size_t(s)];
    CGAL::box_self_intersection_d<CGAL::Sequential_tag>(list.begin(), list.end(), narrow,
                                                        kBoxCutoff);
  };
  std::vector<std::exception_ptr> failed(static_cast<size_t>(threads));
  std::vector<std::thread> workers;
  for (int s = 1; s < threads; ++s)
    workers.emplace_back([&, s] {
      try {
        sweep(s);
      } catch (...) {
        failed[size_t(s)] = std::current_exception();
      }
    });
  try {
    sweep(0);
  } catch (...) {
    failed[0] = std::current_exception();
  }
  for (auto& w : workers) w.join();
  for (const auto& e : failed)
    if (e) std::rethrow_exception(e);
  for (const auto& f : found) out.pairs.insert(out.pairs.end(), f.begin(), f.end());
  std::sort(out.pairs.begin(), out.pairs.end());
  return out;
}

std::vector<TrianglePair> confirm_intersections(const Positions& vertices,
                                                const Triangles& triangles,
                                                const std::vector<TrianglePair>& candidates) {
  const char* what = "intersection test";
  const long n = triangles.rows();
  for (const auto& [a, b] : candidates) {
    check(a >= 0 && a < n && b >= 0 && b < n,
          std::string(what) + ": pair (" + std::to_string(a) + ", " + std::to_string(b) +
              ") names a triangle outside [0, " + std::to_string(n) + ")");
    check(a != b, std::string(what) + ": triangle " + std::to_string(a) + " is paired with itself");
  }
  // Only the triangles named are checked and their corners converted: a caller may confirm a
  // few candidates of a large mesh.
  std::vector<Point> p(size_t(vertices.rows()));
  std::vector<char> ready(size_t(vertices.rows()), 0);
  auto prepare = [&](int t) {
    for (int k = 0; k < 3; ++k) {
      const int i = triangles(t, k);
      check(i >= 0 && i < vertices.rows(),
            std::string(what) + ": triangle " + std::to_string(t) + " has vertex index " +
                std::to_string(i) + ", outside [0, " + std::to_string(vertices.rows()) + ")");
      if (ready[size_t(i)]) continue;
      check_finite_vertex(vertices, i, what);
      p[size_t(i)] = Point(vertices(i, 0), vertices(i, 1), vertices(i, 2));
      ready[size_t(i)] = 1;
    }
  };
  for (const auto& [a, b] : candidates) {
    prepare(a);
    prepare(b);
  }
  const Geometry g{p};
  std::vector<TrianglePair> out;
  for (const auto& [a, b] : candidates)
    if (faces_intersect(g, classify(p, triangles, a), classify(p, triangles, b)))
      out.emplace_back(a, b);
  return out;
}

// -------------------------------------------------------------------------------------------------
// Alpha wrapping.

namespace {

using SurfaceMesh = CGAL::Surface_mesh<Point>;

// The box the wrap fills: the corners of the input's triangles, grown by the offset.
struct Bounds {
  Vec3 min, max;
  double diagonal() const { return (max - min).norm(); }
  double area() const {
    const Vec3 e = max - min;
    return 2 * (e.x() * e.y() + e.y() * e.z() + e.z() * e.x());
  }
};

void check_options(const WrapOptions& o) {
  check(o.alpha > 0 && std::isfinite(o.alpha),
        "alpha wrap: alpha must be positive and finite (got " + std::to_string(o.alpha) + ")");
  check(o.offset > 0 && std::isfinite(o.offset),
        "alpha wrap: offset must be positive and finite (got " + std::to_string(o.offset) + ")");
  check(o.max_faces >= 1, "alpha wrap: max_faces must be at least 1");
}

Bounds wrap_bounds(const Positions& v, const Triangles& f, double offset) {
  const char* what = "alpha wrap";
  check(f.rows() > 0 && v.rows() > 0, "alpha wrap: the input has no triangles");
  check_indices(f, v.rows(), what);
  check_finite(v, what);
  Bounds b{Vec3::Constant(1e300), Vec3::Constant(-1e300)};
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k) {
      b.min = b.min.cwiseMin(v.row(f(t, k)).transpose());
      b.max = b.max.cwiseMax(v.row(f(t, k)).transpose());
    }
  b.min.array() -= offset;
  b.max.array() += offset;
  return b;
}

// Rides on CGAL's wrapping visitor (the hooks of Alpha_wrap_3's flood fill): counts the Steiner
// points the refinement inserts, reports progress against the expected count, stops on cancel or
// when the wrap outgrows the work bound. Throwing out of the flood fill only unwinds the wrapper's
// own containers.
struct WrapVisitor : CGAL::Alpha_wraps_3::internal::Wrapping_default_visitor {
  const WrapOptions* options = nullptr;
  double expected_points = 1;
  long inserted = 0, gates = 0;

  template <typename Wrapper, typename Gate>
  void before_facet_treatment(const Wrapper&, const Gate&) {
    if (++gates % 4096 == 0) report();
  }
  template <typename Wrapper, typename VertexHandle>
  void after_Steiner_point_insertion(const Wrapper&, VertexHandle) {
    // A closed surface has about two triangles per vertex, and the vertices are these points.
    if (2.0 * double(++inserted) > options->max_faces)
      throw Error(
          "alpha wrap: stopped at " + std::to_string(inserted) + " points, about " +
          std::to_string(2 * inserted) + " triangles (max_faces is " +
          std::to_string(long(options->max_faces)) +
          "): the input has openings or gaps wider than alpha = " + std::to_string(options->alpha) +
          " m that the wrap goes into; raise alpha or max_faces");
    if (inserted % 256 == 0) report();
  }
  void report() const {
    report_progress(options->progress, std::min(0.95, double(inserted) / expected_points),
                    "wrapping");
  }
};

TriMesh to_tri_mesh(const SurfaceMesh& sm) {
  TriMesh m;
  std::vector<int> index(sm.number_of_vertices() + sm.number_of_removed_vertices(), -1);
  m.vertices.resize(long(sm.number_of_vertices()), 3);
  int n = 0;
  for (auto v : sm.vertices()) {
    const Point& q = sm.point(v);
    m.vertices.row(n) << q.x(), q.y(), q.z();
    index[v.idx()] = n++;
  }
  m.triangles.resize(long(sm.number_of_faces()), 3);
  long t = 0;
  for (auto f : sm.faces()) {
    int k = 0;
    for (auto v : CGAL::vertices_around_face(sm.halfedge(f), sm))
      m.triangles(t, k++) = index[v.idx()];
    ++t;
  }
  return m;
}

}  // namespace

WrapOptions wrap_options_for_edge_length(double edge_length) {
  check(edge_length > 0 && std::isfinite(edge_length),
        "alpha wrap: the wanted edge length must be positive and finite (got " +
            std::to_string(edge_length) + ")");
  WrapOptions o;
  o.alpha = edge_length / 1.3;
  o.offset = o.alpha / 6;
  return o;
}

double wrap_face_estimate(const Positions& vertices, const Triangles& triangles,
                          const WrapOptions& options) {
  check_options(options);
  return wrap_bounds(vertices, triangles, options.offset).area() / (options.alpha * options.alpha);
}

TriMesh alpha_wrap(const Positions& vertices, const Triangles& triangles,
                   const WrapOptions& options) {
  const double estimate = wrap_face_estimate(vertices, triangles, options);
  if (estimate > options.max_faces) {
    const double diagonal = wrap_bounds(vertices, triangles, options.offset).diagonal();
    throw Error("alpha wrap: alpha = " + std::to_string(options.alpha) + " m (offset " +
                std::to_string(options.offset) + " m) would give about " +
                std::to_string(long(std::min(estimate, 1e18))) + " triangles for a wrap " +
                std::to_string(diagonal) + " m across (max_faces is " +
                std::to_string(long(options.max_faces)) + "); raise alpha");
  }
  const std::vector<Point> p = to_points(vertices);
  std::vector<std::array<size_t, 3>> faces;
  faces.reserve(size_t(triangles.rows()));
  for (long t = 0; t < triangles.rows(); ++t) {
    const int a = triangles(t, 0), b = triangles(t, 1), c = triangles(t, 2);
    // CGAL's oracle skips degenerate triangles; with none left it has nothing to wrap.
    if (!CGAL::collinear(p[size_t(a)], p[size_t(b)], p[size_t(c)]))
      faces.push_back({size_t(a), size_t(b), size_t(c)});
  }
  check(!faces.empty(), "alpha wrap: every triangle of the input has zero area");
  report_progress(options.progress, 0.0, "wrapping");
  WrapVisitor visitor;
  visitor.options = &options;
  // Wraps come out at 0.8-1.4 x the estimate; a closed surface has two triangles per vertex.
  visitor.expected_points = std::max(1.0, 1.2 * estimate / 2);
  SurfaceMesh wrap;
  // The visitor belongs to the output's named parameters (the last argument): given as the
  // input's, it would be ignored without a word.
  CGAL::alpha_wrap_3(p, faces, options.alpha, options.offset, wrap,
                     CGAL::parameters::default_values(), CGAL::parameters::visitor(visitor));
  TriMesh out = to_tri_mesh(wrap);
  if (auto problem = closed_manifold_problem(out.vertices, out.triangles))
    throw Error("alpha wrap: the result is not a closed manifold (" + *problem + ")");
  report_progress(options.progress, 1.0, "wrapped");
  return out;
}

}  // namespace leman::mesh
