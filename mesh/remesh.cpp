// The one CGAL translation unit: its templates are slow to compile, keep them here only.
#include "mesh/remesh.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/compute_normal.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/subdivision_method_3.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "core/error.h"
#include "mesh/closest.h"

namespace leman::mesh {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using SurfaceMesh = CGAL::Surface_mesh<Point>;
namespace PMP = CGAL::Polygon_mesh_processing;

SurfaceMesh to_cgal(const TriMesh& m) {
  SurfaceMesh sm;
  std::vector<SurfaceMesh::Vertex_index> vid;
  vid.reserve(size_t(m.vertices.rows()));
  for (long i = 0; i < m.vertices.rows(); ++i)
    vid.push_back(sm.add_vertex(Point(m.vertices(i, 0), m.vertices(i, 1), m.vertices(i, 2))));
  for (long t = 0; t < m.triangles.rows(); ++t) {
    const auto f = sm.add_face(vid[size_t(m.triangles(t, 0))], vid[size_t(m.triangles(t, 1))],
                               vid[size_t(m.triangles(t, 2))]);
    check(f != SurfaceMesh::null_face(),
          "remesh: triangle " + std::to_string(t) + " cannot be added (non-manifold input)");
  }
  return sm;
}

TriMesh from_cgal(SurfaceMesh& sm) {
  sm.collect_garbage();
  TriMesh m;
  m.vertices.resize(long(sm.number_of_vertices()), 3);
  for (auto v : sm.vertices()) {
    const Point& p = sm.point(v);
    m.vertices.row(long(v.idx())) << p.x(), p.y(), p.z();
  }
  m.triangles.resize(long(sm.number_of_faces()), 3);
  long t = 0;
  for (auto f : sm.faces()) {
    int k = 0;
    for (auto v : CGAL::vertices_around_face(sm.halfedge(f), sm)) m.triangles(t, k++) = int(v.idx());
    ++t;
  }
  return m;
}

}  // namespace

MeshQuality mesh_quality(const Positions& v, const Triangles& f) {
  MeshQuality q;
  q.min_angle_deg = 180;
  double sum = 0, sum2 = 0;
  q.edge_min = 1e300;
  q.edge_max = 0;
  const auto edges = unique_edges(f);
  for (auto [a, b] : edges) {
    const double l = (v.row(a) - v.row(b)).norm();
    sum += l;
    sum2 += l * l;
    q.edge_min = std::min(q.edge_min, l);
    q.edge_max = std::max(q.edge_max, l);
  }
  const double n = double(std::max<size_t>(edges.size(), 1));
  q.edge_mean = sum / n;
  q.edge_cv = std::sqrt(std::max(0.0, sum2 / n - q.edge_mean * q.edge_mean)) / std::max(q.edge_mean, 1e-300);
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k) {
      const Vec3 a = v.row(f(t, k)), b = v.row(f(t, (k + 1) % 3)), c = v.row(f(t, (k + 2) % 3));
      const Vec3 u = b - a, w = c - a;
      const double cosv = u.dot(w) / std::max(u.norm() * w.norm(), 1e-300);
      q.min_angle_deg = std::min(q.min_angle_deg, std::acos(std::clamp(cosv, -1.0, 1.0)) * 180 / M_PI);
    }
  return q;
}

double edges_within(const Positions& v, const Triangles& f, double target, double lo, double hi) {
  const auto edges = unique_edges(f);
  long in = 0;
  for (auto [a, b] : edges) {
    const double l = (v.row(a) - v.row(b)).norm();
    in += l >= lo * target && l <= hi * target;
  }
  return edges.empty() ? 0.0 : double(in) / double(edges.size());
}

double remesh_triangle_estimate(double area, double edge_length) {
  // CGAL splits above 4/3 L and collapses below 4/5 L: faces come out at about 2.7 area / L^2.
  return 2.7 * area / (edge_length * edge_length);
}

namespace {

constexpr double kMaxTriangles = 2.0e7;

void check_input(const TriMesh& in, const std::string& what) {
  if (auto problem = closed_manifold_problem(in.vertices, in.triangles))
    throw Error(what + ": the input is not a closed manifold (" + *problem + ")");
}

void check_size(double triangles, const std::string& what, const std::string& hint) {
  if (triangles < kMaxTriangles) return;  // (false for NaN: refused too)
  char count[32];
  std::snprintf(count, sizeof count, "%.3g", triangles);  // it may be past any integer type
  throw Error(what + " would give about " + count + " triangles (the limit is " +
              std::to_string(long(kMaxTriangles)) + "); " + hint);
}

// Springs of rest length `target` along every edge, moved in the tangent plane (Jacobi, damped)
// and projected back onto the input surface: evens out the lengths the split / collapse / flip
// passes leave behind without changing the shape or the topology.
void equalise(SurfaceMesh& sm, double target, const ClosestPoint& surface, int sweeps) {
  sm.collect_garbage();
  const size_t n = sm.number_of_vertices();
  std::vector<Vec3> move(n);
  for (int s = 0; s < sweeps; ++s) {
    for (auto v : sm.vertices()) {
      const Point& p = sm.point(v);
      Vec3 acc = Vec3::Zero();
      int valence = 0;
      for (auto h : CGAL::halfedges_around_target(sm.halfedge(v), sm)) {
        const Point& q = sm.point(sm.source(h));
        const Vec3 e(q.x() - p.x(), q.y() - p.y(), q.z() - p.z());
        const double l = e.norm();
        if (l > 0) acc += e * ((l - target) / l);
        ++valence;
      }
      const auto nk = PMP::compute_vertex_normal(v, sm);
      const Vec3 nrm(nk.x(), nk.y(), nk.z());
      acc *= 0.5 / std::max(valence, 1);
      Vec3 m = acc - nrm * nrm.dot(acc);
      if (m.norm() > 0.25 * target) m *= 0.25 * target / m.norm();  // small steps: no fold-overs
      move[v.idx()] = m;
    }
    for (auto v : sm.vertices()) {
      const Point& p = sm.point(v);
      const Vec3 q = Vec3(p.x(), p.y(), p.z()) + move[v.idx()];
      const Vec3 on = surface.closest(q).point;
      sm.point(v) = Point(on.x(), on.y(), on.z());
    }
  }
}

}  // namespace

TriMesh isotropic_remesh(const TriMesh& in, const RemeshOptions& opt) {
  check(opt.edge_length > 0 && std::isfinite(opt.edge_length),
        "remesh: the target edge length must be positive");
  check(opt.iterations >= 1 && opt.iterations <= 100, "remesh: iterations must be within [1, 100]");
  check(opt.equalise_rounds >= 0 && opt.equalise_rounds <= 20,
        "remesh: equalise_rounds must be within [0, 20]");
  check_input(in, "remesh");
  // Refuse absurd targets before allocating anything.
  check_size(remesh_triangle_estimate(surface_area(in.vertices, in.triangles), opt.edge_length),
             "remesh: edge length " + std::to_string(opt.edge_length) + " m",
             "choose a larger edge length");
  SurfaceMesh sm = to_cgal(in);
  const int total = opt.iterations + 1 + 2 * opt.equalise_rounds;
  int done = 0;
  for (int it = 0; it < opt.iterations; ++it) {
    report_progress(opt.progress, double(done) / total, "remeshing");
    PMP::isotropic_remeshing(faces(sm), opt.edge_length, sm, CGAL::parameters::number_of_iterations(1));
    ++done;
  }
  // Split / collapse leave the median edge off the target (short when coarsening: collapses are
  // cautious), and the lengths spread. Equalisation: a round at a target corrected by the median,
  // then tangential spring relaxation alternating with split / collapse. It is kept only when it
  // gives more edges within [0.8, 1.33] x target without worse triangles.
  if (opt.equalise_rounds > 0) {
    TriMesh plain = from_cgal(sm);
    if (auto problem = closed_manifold_problem(plain.vertices, plain.triangles))
      throw Error("remesh: the result is not a closed manifold (" + *problem + ")");
    const MeshQuality plain_q = mesh_quality(plain.vertices, plain.triangles);
    const double plain_within = edges_within(plain.vertices, plain.triangles, opt.edge_length);
    std::vector<double> lengths;
    lengths.reserve(sm.number_of_edges());
    for (auto e : sm.edges()) lengths.push_back(PMP::edge_length(e, sm));
    std::nth_element(lengths.begin(), lengths.begin() + long(lengths.size() / 2), lengths.end());
    const double ratio = lengths[lengths.size() / 2] / opt.edge_length;
    const double cgal_target = std::clamp(opt.edge_length / ratio, 0.85 * opt.edge_length, 1.2 * opt.edge_length);
    report_progress(opt.progress, double(done++) / total, "remeshing");
    PMP::isotropic_remeshing(faces(sm), cgal_target, sm, CGAL::parameters::number_of_iterations(2));
    const ClosestPoint surface(in.vertices, in.triangles);
    for (int r = 0; r < opt.equalise_rounds; ++r) {
      report_progress(opt.progress, double(done++) / total, "equalising edge lengths");
      equalise(sm, opt.edge_length, surface, 10);
      report_progress(opt.progress, double(done++) / total, "remeshing");
      PMP::isotropic_remeshing(faces(sm), cgal_target, sm,
                               CGAL::parameters::number_of_iterations(1).number_of_relaxation_steps(0));
    }
    equalise(sm, opt.edge_length, surface, 5);
    TriMesh even = from_cgal(sm);
    const MeshQuality even_q = mesh_quality(even.vertices, even.triangles);
    const bool better = edges_within(even.vertices, even.triangles, opt.edge_length) > plain_within &&
                        even_q.min_angle_deg >= std::min(plain_q.min_angle_deg - 3.0, 25.0) &&
                        !closed_manifold_problem(even.vertices, even.triangles);
    report_progress(opt.progress, 1.0, "remeshed");
    return better ? even : plain;
  }
  report_progress(opt.progress, 1.0, "remeshed");
  TriMesh out = from_cgal(sm);
  if (auto problem = closed_manifold_problem(out.vertices, out.triangles))
    throw Error("remesh: the result is not a closed manifold (" + *problem + ")");
  return out;
}

TriMesh loop_subdivide(const TriMesh& in, int levels, const ProgressFn& progress) {
  check(levels >= 1 && levels <= 6, "subdivide: levels must be within [1, 6]");
  check_input(in, "subdivide");
  check_size(double(in.triangles.rows()) * std::pow(4.0, levels),
             "subdivide: " + std::to_string(levels) + " Loop levels", "use fewer levels");
  SurfaceMesh sm = to_cgal(in);
  for (int l = 0; l < levels; ++l) {
    report_progress(progress, double(l) / levels, "Loop subdivision");
    CGAL::Subdivision_method_3::Loop_subdivision(sm, CGAL::parameters::number_of_iterations(1));
  }
  report_progress(progress, 1.0, "subdivided");
  TriMesh out = from_cgal(sm);
  if (auto problem = closed_manifold_problem(out.vertices, out.triangles))
    throw Error("subdivide: the result is not a closed manifold (" + *problem + ")");
  return out;
}

bool self_intersects(const TriMesh& m) {
  SurfaceMesh sm = to_cgal(m);
  return PMP::does_self_intersect(sm);
}

}  // namespace leman::mesh
