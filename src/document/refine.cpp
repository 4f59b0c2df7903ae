#include "document/refine.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "core/error.h"
#include "mesh/closest.h"

namespace leman::model {
namespace {

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

}  // namespace

SkinRest transfer_layers(const SkinRest& from, const mesh::TriMesh& to, const Skeleton& skeleton) {
  const std::vector<Iso3> rest = skeleton.forward(skeleton.rest_pose());
  const mesh::ClosestPoint surface(from.mesh.vertices, from.mesh.triangles);
  const long n = to.vertices.rows();
  SkinRest s;
  s.mesh = to;
  s.area = mesh::vertex_areas(to.vertices, to.triangles);
  s.fat.resize(n);
  s.tissue_stiffness.resize(n);
  s.tissue_damping.resize(n);
  s.anchor_link.resize(n);
  s.anchor_local.resize(n, 3);
  s.pin_link.resize(n);
  s.pin_local.resize(n, 3);
  for (long i = 0; i < n; ++i) {
    const Vec3 p = to.vertices.row(i);
    const mesh::SurfacePoint sp = surface.closest(p);
    const auto tri = from.mesh.triangles.row(sp.triangle);
    int dominant = 0;
    sp.bary.maxCoeff(&dominant);
    double fat = 0, ks = 0, kd = 0;
    Vec3 anchor = Vec3::Zero();
    for (int k = 0; k < 3; ++k) {
      const int c = tri[k];
      const double b = sp.bary[k];
      fat += b * from.fat[c];
      ks += b * from.tissue_stiffness[c];
      kd += b * from.tissue_damping[c];
      anchor += b * (rest[size_t(from.anchor_link[c])] * Vec3(from.anchor_local.row(c)));
    }
    const int corner = tri[dominant];
    s.fat[i] = fat;
    s.tissue_stiffness[i] = ks;
    s.tissue_damping[i] = kd;
    const int link = from.anchor_link[corner];
    s.anchor_link[i] = link;
    s.anchor_local.row(i) = (rest[size_t(link)].inverse() * anchor).transpose();
    const int pin = from.pin_link[corner];
    s.pin_link[i] = pin;
    const Vec3 pin_local = pin >= 0 ? Vec3(rest[size_t(pin)].inverse() * p) : Vec3::Zero();
    s.pin_local.row(i) = pin_local.transpose();
  }
  return s;
}

Scene refine_scene(const Scene& scene, const Rig& rig, const RefineOptions& opt, RefineReport* report) {
  const auto t0 = std::chrono::steady_clock::now();
  check((opt.factor > 0) != (opt.edge_length > 0),
        "refine: give exactly one of a factor and an edge length");
  check(opt.factor <= 0 || (std::isfinite(opt.factor) && opt.factor >= 1 && opt.factor <= 64),
        "refine: the factor must be within [1, 64]");
  check(opt.edge_length <= 0 || std::isfinite(opt.edge_length),
        "refine: the edge length must be a positive number of metres");
  const SkinRest& low = rig.skin;
  const mesh::MeshQuality before = mesh::mesh_quality(low.mesh.vertices, low.mesh.triangles);
  const double target = opt.edge_length > 0 ? opt.edge_length : before.edge_mean / opt.factor;
  // The size is estimated from area / edge^2 and refused before any work starts.
  const double area = mesh::surface_area(low.mesh.vertices, low.mesh.triangles);
  // Everything in double until it is known to fit: a tiny edge gives an infinite estimate.
  int levels = 0;
  double estimate = 0;
  if (opt.loop) {
    const double exact = std::log2(before.edge_mean / target);
    check(std::isfinite(exact) && exact <= 6.5,
          "refine: Loop subdivision to an edge of " + num(target) + " m needs more than 6 levels; at most 6");
    levels = std::max(1, int(std::lround(exact)));
    check(levels <= 6, "refine: Loop subdivision needs " + std::to_string(levels) + " levels; at most 6");
    estimate = double(low.mesh.vertices.rows()) * std::pow(4.0, levels);
  } else {
    estimate = mesh::remesh_triangle_estimate(area, target) / 2.0;
  }
  if (!(estimate <= double(kMaxRefinedVertices)))
    throw Error("refine: an edge length of " + num(target) + " m would give about " + num(estimate) +
                " skin vertices (the limit is " + std::to_string(kMaxRefinedVertices) +
                "); choose a larger edge length or factor");
  check(target >= 1e-4 && target <= 1, "refine: an edge length of " + num(target) +
                                           " m is outside the [0.0001, 1] m a scene holds");
  mesh::TriMesh fine;
  if (opt.loop) {
    fine = mesh::loop_subdivide(low.mesh, levels, opt.progress);
  } else {
    mesh::RemeshOptions ro;
    ro.edge_length = target;
    ro.iterations = 5;
    ro.progress = [&](double f, const std::string& stage) {
      return !opt.progress || opt.progress(0.9 * f, stage);
    };
    fine = mesh::isotropic_remesh(low.mesh, ro);
  }
  mesh::reorder_spatially(fine);
  report_progress(opt.progress, 0.92, "transferring layers");
  auto layers = std::make_shared<SkinRest>(transfer_layers(low, fine, scene.skeleton));
  Scene out = scene;
  out.skin.source = "layers";
  out.skin.mesh.clear();  // named when saved
  out.skin.edge_length = target;
  out.skin_layers = layers;
  out.fat_paint.clear();     // folded into the layers
  out.tissue_paint.clear();
  out.pins.clear();
  if (report) {
    report->vertices_before = low.mesh.vertices.rows();
    report->vertices_after = fine.vertices.rows();
    report->target_edge = target;
    report->before = before;
    report->after = mesh::mesh_quality(fine.vertices, fine.triangles);
    report->edges_within = mesh::edges_within(fine.vertices, fine.triangles, target);
    const mesh::ClosestPoint old_surface(low.mesh.vertices, low.mesh.triangles);
    const auto d = mesh::distance_to_surface(fine.vertices, old_surface);
    report->rest_mean_distance = d.mean;
    report->rest_max_distance = d.max;
  }
  report_progress(opt.progress, 1.0, "refined");
  if (report)
    report->ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

double edge_length_for_vertices(const mesh::TriMesh& skin, long vertices) {
  return mesh::mesh_quality(skin.vertices, skin.triangles).edge_mean *
         std::sqrt(double(skin.vertices.rows()) / double(std::max(vertices, 1L)));
}

}  // namespace leman::model
