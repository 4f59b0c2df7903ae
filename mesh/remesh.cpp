// The one CGAL translation unit: its templates are slow to compile, keep them here only.
#include "mesh/remesh.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Surface_mesh.h>

#include <cmath>
#include <vector>

#include "core/error.h"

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

TriMesh isotropic_remesh(const TriMesh& in, const RemeshOptions& opt) {
  check(opt.edge_length > 0 && std::isfinite(opt.edge_length),
        "remesh: the target edge length must be positive");
  check(opt.iterations >= 1 && opt.iterations <= 100, "remesh: iterations must be within [1, 100]");
  if (auto problem = closed_manifold_problem(in.vertices, in.triangles))
    throw Error("remesh: the input is not a closed manifold (" + *problem + ")");
  // CGAL splits above 4/3 L and collapses below 4/5 L, so faces ~ 2.7 area / L^2: refuse absurd
  // targets before allocating anything.
  const double estimate = 2.7 * surface_area(in.vertices, in.triangles) / (opt.edge_length * opt.edge_length);
  check(estimate < 2.0e7, "remesh: edge length " + std::to_string(opt.edge_length) +
                              " m would give about " + std::to_string(long(estimate)) +
                              " triangles; choose a larger edge length");
  SurfaceMesh sm = to_cgal(in);
  PMP::isotropic_remeshing(faces(sm), opt.edge_length, sm,
                           CGAL::parameters::number_of_iterations(unsigned(opt.iterations)));
  TriMesh out = from_cgal(sm);
  if (auto problem = closed_manifold_problem(out.vertices, out.triangles))
    throw Error("remesh: the result is not a closed manifold (" + *problem + ")");
  return out;
}

}  // namespace leman::mesh
