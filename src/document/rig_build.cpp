#include "document/rig_build.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "core/files.h"
#include "core/memory.h"
#include "mesh/obj_io.h"
#include "mesh/ply_io.h"
#include "document/skin_layers.h"
#include "mesh/remesh.h"
#include "implicit/brush.h"
#include "implicit/sculpt.h"

namespace leman::model {
namespace {

// What a rig-building message names: the scene's file (or its name) and, given, the muscle.
std::string scene_label(const Scene& scene) {
  if (!scene.file.empty()) return scene.file;
  return scene.name.empty() ? std::string("the scene") : "scene '" + excerpt(scene.name) + "'";
}

std::string muscle_label(const Scene& scene, size_t i) {
  return scene_label(scene) + ": muscles[" + std::to_string(i) + "] '" + excerpt(scene.muscles[i].name) + "'";
}


Iso3 muscle_frame(const Muscle& m) {
  Iso3 t = Iso3::Identity();
  t.translation() = m.position;
  t.linear() = euler_xyz_deg(m.rotation);
  return t;
}

mesh::TriMesh generate_skin(const Rig& rig, const Scene& scene, const std::vector<Iso3>& rest,
                            mesh::CleanReport& report) {
  const implicit::UnionQuery muscles = rig.muscles_at(rest);
  // Contour finer than the target when remeshing follows, so the remesher has detail to keep.
  const double h = scene.skin.edge_length * (scene.skin.remesh ? 0.75 : 1.0);
  const Box3 bounds = muscles.bounds().padded(scene.fat.thickness + 2 * h);
  mesh::TriMesh m;
  implicit::contour_field(
      [&](const Positions& p, VecX& d) { muscles.distance(p, d); }, bounds, h,
      scene.fat.thickness, m.vertices, m.triangles);
  report = mesh::clean(m);
  if (auto problem = mesh::closed_manifold_problem(m.vertices, m.triangles))
    throw Error("skin generation: the generated surface is not a closed manifold (" + *problem +
                "); try a smaller skin.edge_length");
  if (scene.skin.remesh) {
    // Well-shaped triangles for the membrane: isotropic remeshing to the target edge length.
    mesh::RemeshOptions ro;
    ro.edge_length = scene.skin.edge_length;
    m = mesh::isotropic_remesh(m, ro);
  }
  return m;
}

// Index of the joint whose bone segment (parent origin -> joint origin, owned by the parent) or
// origin is nearest to p: used for anchors of vertices far from every muscle.
int nearest_link(const Skeleton& sk, const std::vector<Iso3>& rest, const Vec3& p) {
  int best = 0;
  double best_d = 1e300;
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    const Vec3 b = rest[j].translation();
    double d = (p - b).squaredNorm();
    int owner = int(j);
    const int parent = sk.joints[j].parent;
    if (parent >= 0) {
      const Vec3 a = rest[size_t(parent)].translation();
      const Vec3 ab = b - a;
      const double t = ab.squaredNorm() > 0 ? std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0) : 0.0;
      const double ds = (p - (a + t * ab)).squaredNorm();
      if (ds < d) {
        d = ds;
        owner = parent;
      }
    }
    if (d < best_d) {
      best_d = d;
      best = owner;
    }
  }
  return best;
}

// Which joint planes each free vertex keeps to: of the joints of its anchor link (the link's own
// joint, with its parent, and the link's children) the two whose rest planes are nearest, among
// those whose centre is within the longer of the joint's two bones. A vertex on a plane at rest
// does not keep to it.
void sides(const Skeleton& sk, const std::vector<Iso3>& rest, const SkinRest& s, double gap, AnchorBlend& b) {
  const size_t nj = sk.joints.size();
  std::vector<double> reach(nj, 0.0);
  for (size_t j = 0; j < nj; ++j) {
    const int p = b.parent[j];
    if (p < 0) continue;
    const double len = (rest[j].translation() - rest[size_t(p)].translation()).norm();
    reach[j] = std::max(reach[j], len);
    reach[size_t(p)] = std::max(reach[size_t(p)], len);
  }
  const long n = s.mesh.vertices.rows();
  for (long i = 0; i < n; ++i) {
    if (s.pin_link[i] >= 0) continue;
    const int a = s.anchor_link[i];
    const Vec3 x = s.mesh.vertices.row(i);
    const auto consider = [&](size_t c) {
      if (b.parent[c] < 0 || b.axis[c].isZero()) return;
      const Vec3 centre = rest[c].translation();
      const double along = (x - centre).dot(b.axis[c]);
      if (along == 0 || (x - centre).norm() > reach[c]) return;
      // Slot 0 the nearest plane, slot 1 the next.
      int slot = 2;
      while (slot > 0 && (b.side_joint(i, slot - 1) < 0 || std::abs(along) < std::abs(b.side_along(i, slot - 1)))) --slot;
      if (slot > 1) return;
      if (slot == 0) {
        b.side_joint(i, 1) = b.side_joint(i, 0);
        b.side_along(i, 1) = b.side_along(i, 0);
        b.side_margin(i, 1) = b.side_margin(i, 0);
      }
      b.side_joint(i, slot) = int(c);
      b.side_along(i, slot) = along;
      b.side_margin(i, slot) = gap * std::abs(along);
    };
    consider(size_t(a));
    for (size_t c = 0; c < nj; ++c)
      if (b.parent[c] == a) consider(c);
  }
}

// The anchors that follow both links of a joint, and how much of each. A vertex of link a is
// blended across the joint of a with its parent, or of a child of a with a, when it lies within
// `r` of the plane through the joint's centre square to the parent's bone, r being `fraction`
// of the shorter of the two bones (the nearest such plane, relative to its r, when there are
// several). The child link's share rises smoothly from 0 at r before the plane to 1 at r past it.
AnchorBlend blend_anchors(const Skeleton& sk, const std::vector<Iso3>& rest, const SkinRest& s, double fraction,
                          double gap) {
  AnchorBlend b;
  const long n = s.mesh.vertices.rows();
  b.rest_joints = rest;
  b.other = VecXi::Constant(n, -1);
  b.joint = VecXi::Constant(n, -1);
  b.weight = VecX::Zero(n);
  b.side_joint.setConstant(n, 2, -1);
  b.side_along.setZero(n, 2);
  b.side_margin.setZero(n, 2);
  const size_t nj = sk.joints.size();
  b.parent.assign(nj, -1);
  b.axis.assign(nj, Vec3::Zero());
  for (size_t j = 0; j < nj; ++j) {
    const int p = sk.joints[j].parent;
    b.parent[j] = p;
    if (p < 0) continue;
    const Vec3 bone = rest[j].translation() - rest[size_t(p)].translation();
    if (bone.norm() >= 1e-9) b.axis[j] = bone.normalized();
  }
  if (gap > 0) sides(sk, rest, s, gap, b);
  if (!(fraction > 0)) return b;
  // Per joint c with a parent: its centre, the parent's bone direction, the blend radius.
  std::vector<Vec3> axis(nj, Vec3::Zero());
  std::vector<double> radius(nj, 0.0);
  std::vector<double> child_bone(nj, 0.0);  // each joint's longest bone to a child
  for (size_t j = 0; j < nj; ++j) {
    const int p = sk.joints[j].parent;
    if (p >= 0)
      child_bone[size_t(p)] =
          std::max(child_bone[size_t(p)], (rest[j].translation() - rest[size_t(p)].translation()).norm());
  }
  for (size_t j = 0; j < nj; ++j) {
    const int p = sk.joints[j].parent;
    if (p < 0) continue;
    const Vec3 bone = rest[j].translation() - rest[size_t(p)].translation();
    const double parent_len = bone.norm(), child_len = child_bone[j] > 0 ? child_bone[j] : parent_len;
    if (parent_len < 1e-9) continue;
    axis[j] = bone / parent_len;
    radius[j] = fraction * std::min(parent_len, child_len);
  }
  for (long i = 0; i < n; ++i) {
    if (s.pin_link[i] >= 0) continue;
    const int a = s.anchor_link[i];
    const Vec3 x = s.mesh.vertices.row(i);
    double best = 1.0;  // |s| / r of the nearest plane so far; only those within r count
    const auto consider = [&](int c) {
      if (radius[size_t(c)] <= 0) return;
      const Vec3 centre = rest[size_t(c)].translation();
      const double r = radius[size_t(c)], along = (x - centre).dot(axis[size_t(c)]);
      if (std::abs(along) / r >= best || (x - centre).norm() > 3 * r) return;
      best = std::abs(along) / r;
      const double t = 0.5 + 0.5 * along / r, child_share = t * t * (3 - 2 * t);
      const int parent = sk.joints[size_t(c)].parent;
      b.joint[i] = c;
      b.other[i] = a == c ? parent : c;
      b.weight[i] = a == c ? 1.0 - child_share : child_share;
    };
    if (sk.joints[size_t(a)].parent >= 0) consider(a);
    for (size_t c = 0; c < nj; ++c)
      if (sk.joints[c].parent == a) consider(int(c));
  }
  return b;
}

// Layers of a skin the rig built or read: defaults, paint, anchors on the nearest muscle's link.
void derive_layers(const Scene& scene, const Rig& rig, const std::vector<Iso3>& rest, SkinRest& s) {
  const Skeleton& sk = scene.skeleton;
  mesh::reorder_spatially(s.mesh);
  const long n = s.mesh.vertices.rows();
  s.area = mesh::vertex_areas(s.mesh.vertices, s.mesh.triangles);
  s.fat = VecX::Constant(n, scene.fat.thickness);
  s.tissue_stiffness = VecX::Constant(n, scene.tissue.stiffness);
  s.tissue_damping = VecX::Constant(n, scene.tissue.damping);
  apply_paint(scene.fat_paint, s.mesh, s.fat);
  apply_paint(scene.tissue_paint, s.mesh, s.tissue_stiffness);
  // Anchors: each vertex is tied to the link carrying its nearest muscle (the layer under it).
  s.anchor_link.resize(n);
  s.anchor_local.resize(n, 3);
  VecX dist;
  Positions grad;
  VecXi which;
  if (!rig.muscle_sets.empty()) {
    rig.muscles_at(rest).query(s.mesh.vertices, dist, grad, which);
  } else {
    which = VecXi::Constant(n, -1);
  }
  for (long i = 0; i < n; ++i) {
    const Vec3 p = s.mesh.vertices.row(i);
    const int link = which[i] >= 0 ? rig.muscle_link[size_t(which[i])] : nearest_link(sk, rest, p);
    s.anchor_link[i] = link;
    s.anchor_local.row(i) = (rest[size_t(link)].inverse() * p).transpose();
  }
  s.pin_link = VecXi::Constant(n, -1);
  s.pin_local = Positions::Zero(n, 3);
}

}  // namespace

namespace {

// Distance from x to the segment a-b.
double segment_distance(const Vec3& x, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((x - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (x - (a + t * ab)).norm();
}

// Vertex visits a stroke costs: every vertex against every segment of each copy.
double stroke_visits(const PaintStroke& s, long vertices) {
  const double copies = double(1 + s.mirror_x + s.mirror_y + s.mirror_z);
  return copies * double(std::max<size_t>(s.path.size(), 2) - 1) * double(vertices);
}

}  // namespace

VecX paint_weights(const PaintStroke& s, const Positions& v) {
  const implicit::Falloff falloff = implicit::parse_falloff(s.falloff);
  const long n = v.rows();
  VecX w = VecX::Zero(n);
  const std::vector<Vec3> dab = {s.centre};
  const std::vector<Vec3>& path = s.path.empty() ? dab : s.path;
  // The copies: the stroke, then mirrored across each plane asked for (in turn, as Blender
  // combines its symmetry axes: x, y, z, xy, xz, yz, xyz).
  std::vector<Vec3> signs = {Vec3(1, 1, 1)};
  const bool mirror[3] = {s.mirror_x, s.mirror_y, s.mirror_z};
  for (int axis = 0; axis < 3; ++axis)
    if (mirror[axis])
      for (size_t k = 0, count = signs.size(); k < count; ++k) {
        Vec3 m = signs[k];
        m[axis] = -1;
        signs.push_back(m);
      }
  VecX distance = VecX::Constant(n, std::numeric_limits<double>::infinity());
  for (const Vec3& sign : signs)
    for (size_t k = 0; k < std::max<size_t>(path.size(), 2) - 1; ++k) {
      const Vec3 a = path[k].cwiseProduct(sign), b = path[std::min(k + 1, path.size() - 1)].cwiseProduct(sign);
      const Vec3 lo = a.cwiseMin(b).array() - s.radius, hi = a.cwiseMax(b).array() + s.radius;
      for (long i = 0; i < n; ++i) {
        const Vec3 x = v.row(i);
        if ((x.array() < lo.array()).any() || (x.array() > hi.array()).any()) continue;
        distance[i] = std::min(distance[i], segment_distance(x, a, b));
      }
    }
  for (long i = 0; i < n; ++i) w[i] = implicit::falloff(falloff, distance[i] / s.radius);
  return w;
}

void apply_paint(const std::vector<PaintStroke>& strokes, const mesh::TriMesh& m, VecX& values) {
  if (strokes.empty()) return;
  const long n = m.vertices.rows();
  // Every stroke visits every vertex per segment of its path: a bound on the work, so a file
  // cannot make this take hours.
  double visits = 0;
  for (const auto& s : strokes) visits += stroke_visits(s, n);
  if (visits > 4e9)
    throw Error("paint: " + std::to_string(strokes.size()) + " strokes over " + std::to_string(n) +
                " skin vertices is more than 4e9 vertex visits (every vertex against every segment of every path); "
                "use fewer or shorter strokes or a coarser skin");
  std::vector<std::vector<int>> ring;
  for (const auto& s : strokes) {
    const VecX w = paint_weights(s, m.vertices);
    if (s.mode == "add") {
      values += s.amount * w;
    } else if (s.mode == "subtract") {
      values = (values - s.amount * w).cwiseMax(0.0);
    } else {
      if (ring.empty()) {
        ring.resize(size_t(n));
        for (const auto& [a, b] : mesh::unique_edges(m.triangles)) {
          ring[size_t(a)].push_back(b);
          ring[size_t(b)].push_back(a);
        }
      }
      const VecX old = values;
      for (long i = 0; i < n; ++i) {
        if (w[i] == 0 || ring[size_t(i)].empty()) continue;
        double mean = 0;
        for (int j : ring[size_t(i)]) mean += old[j];
        mean /= double(ring[size_t(i)].size());
        values[i] = old[i] + s.amount * w[i] * (mean - old[i]);
      }
    }
  }
}

implicit::LevelSet build_muscle_level_set(const Muscle& m, double voxel_size, double band) {
  implicit::LevelSetOptions opt;
  opt.voxel_size = voxel_size;
  opt.exterior_width = band;
  if (m.kind == MuscleKind::blobby) {
    const implicit::Blobby blob = m.blobby;
    const double clamp = band + 4 * voxel_size;
    return implicit::LevelSet::from_field(
        [blob, clamp](const Vec3& p) { return implicit::blobby_seed(blob, p, clamp); },
        implicit::blobby_bounds(blob), opt);
  }
  const implicit::Superquadric shape = m.shape;
  Box3 local;
  local.extend(-shape.axes);
  local.extend(shape.axes);
  return implicit::LevelSet::from_field(
      [shape](const Vec3& p) { return implicit::radial_distance(shape, p); }, local, opt);
}

void place_muscles(const Scene& scene, Rig& rig) {
  const Skeleton& sk = scene.skeleton;
  const std::vector<Iso3> rest = sk.forward(sk.rest_pose());
  rig.muscle_link.clear();
  rig.muscle_local.clear();
  rig.muscle_span.clear();
  for (size_t i = 0; i < scene.muscles.size(); ++i) {
    const Muscle& m = scene.muscles[i];
    rig.muscle_link.push_back(sk.find(m.link));
    rig.muscle_local.push_back(muscle_frame(m));
    std::optional<SpanRig> span;
    if (m.span) {
      SpanRig sp;
      const int link = rig.muscle_link.back();
      sp.insertion_link = sk.find(m.span->insertion_link);
      sp.origin_local = m.span->origin;
      sp.insertion_local = m.span->insertion;
      sp.activation = m.span->activation;
      sp.rest_origin_link = rest[size_t(link)];
      sp.rest_origin = rest[size_t(link)] * sp.origin_local;
      const Vec3 ins = rest[size_t(sp.insertion_link)] * sp.insertion_local;
      sp.rest_length = (ins - sp.rest_origin).norm();
      check(sp.rest_length > 1e-4, muscle_label(scene, i) + ": span: origin and insertion coincide at rest");
      sp.rest_axis = (ins - sp.rest_origin) / sp.rest_length;
      sp.rest_frame = rest[size_t(link)] * rig.muscle_local.back();
      span = sp;
    }
    rig.muscle_span.push_back(span);
  }
}

double muscle_band(const Scene& scene) {
  // The thickest fat any vertex can get: the default plus every stroke that adds.
  double fat = scene.fat.thickness;
  if (scene.skin_layers && scene.skin_layers->fat.size() > 0)
    fat = std::max(fat, scene.skin_layers->fat.maxCoeff());
  for (const auto& p : scene.fat_paint)
    if (p.mode == "add") fat += p.amount;
  // Strokes that pile up cannot widen the band without bound: fat is at most 1 m (a skin-layers
  // file's limit), past which the skin only sees the band's edge.
  return std::min(fat, 1.0) + 4 * scene.implicit.voxel_size;
}

implicit::LevelSet muscle_level_set(const Scene& scene, size_t i) {
  const Muscle& m = scene.muscles[i];
  const double band = muscle_band(scene);
  if (!m.sculpted) return build_muscle_level_set(m, scene.implicit.voxel_size, band);
  if (m.sculpted->exterior_width() < band) {
    // Widening the band fills a shell `band` thick around the surface: sized first, from the
    // surface's box (an upper bound on its area for a muscle-like shape).
    const Box3 b = m.sculpted->surface_bounds();
    const Vec3 e = (b.max - b.min).cwiseMax(0.0);
    const double dx = m.sculpted->voxel_size();
    const double area = 2 * (e.x() * e.y() + e.y() * e.z() + e.z() * e.x());
    check_memory(area / (dx * dx) * (band / dx) * 16, "widening the sculpted level set's band to " +
                     std::to_string(band) + " m", "use thinner fat or a coarser sculpt");
  }
  return implicit::with_band(*m.sculpted, band);
}

namespace {

Rig build(const Scene& scene, const ProgressFn& progress, const RigCache& cache);

}  // namespace

Rig build_rig(const Scene& scene, const ProgressFn& progress, const RigCache& cache) {
  // Every failure names the scene's file and, where one is at fault, the muscle.
  try {
    return build(scene, progress, cache);
  } catch (const Error& e) {
    const std::string what = e.what(), label = scene_label(scene);
    if (what.compare(0, label.size(), label) == 0) throw;
    throw Error(label + ": " + what);
  }
}

namespace {

Rig build(const Scene& scene, const ProgressFn& progress, const RigCache& cache) {
  Rig rig;
  rig.voxel_size = scene.implicit.voxel_size;
  const Skeleton& sk = scene.skeleton;
  const std::vector<Iso3> rest = sk.forward(sk.rest_pose());
  const size_t nm = scene.muscles.size();
  place_muscles(scene, rig);
  const Scene* old = cache.scene && cache.rig ? cache.scene : nullptr;
  const bool same_band = old && old->implicit == scene.implicit && muscle_band(*old) == muscle_band(scene);
  for (size_t i = 0; i < nm; ++i) {
    report_progress(progress, 0.8 * double(i) / double(std::max<size_t>(nm, 1)),
                    "level set " + scene.muscles[i].name);
    const int k = same_band ? old->find_muscle(scene.muscles[i].name) : -1;
    // A muscle whose shape did not change (moved, turned, re-linked) keeps its level set: it
    // lives in the muscle's own frame. The viewer then keeps its drawn mesh too.
    if (k >= 0 && size_t(k) < cache.rig->muscle_sets.size() && old->muscles[size_t(k)].same_shape(scene.muscles[i])) {
      rig.muscle_sets.push_back(cache.rig->muscle_sets[size_t(k)]);
    } else {
      try {
        rig.muscle_sets.push_back(muscle_level_set(scene, i));
      } catch (const Error& e) {
        throw Error(muscle_label(scene, i) + ": " + e.what());
      }
    }
  }
  report_progress(progress, 0.8, "skin");
  SkinRest& s = rig.skin;
  if (scene.skin.source == "layers") {
    // The scene holds the skin and its layers (e.g. refined); strokes and pin regions add on top.
    check(scene.skin_layers != nullptr, "skin.source \"layers\": the skin layers were not loaded");
    s = *scene.skin_layers;
    check_skin_layers(s, sk, "skin layers");
    apply_paint(scene.fat_paint, s.mesh, s.fat);
    apply_paint(scene.tissue_paint, s.mesh, s.tissue_stiffness);
  } else {
    const bool same_skin = old && scene.skin.source == "generate" && old->skin == scene.skin &&
                           old->skeleton == scene.skeleton && old->muscles == scene.muscles &&
                           old->implicit == scene.implicit && old->fat.thickness == scene.fat.thickness &&
                           cache.rig->skin.mesh.vertices.rows() > 0;
    if (same_skin) {
      s.mesh = cache.rig->skin.mesh;  // the surface does not depend on what changed
      rig.skin_clean = cache.rig->skin_clean;
    } else if (scene.skin.source == "generate") {
      check(nm > 0, "skin: there are no muscles yet; a generated skin needs at least one");
      s.mesh = generate_skin(rig, scene, rest, rig.skin_clean);
    } else {
      const std::string path = find_asset(scene.directory, scene.skin.mesh);
      try {
        s.mesh = mesh::read_mesh(path);
      } catch (const Error& e) {
        throw Error("skin.mesh: " + std::string(e.what()));
      }
      if (auto problem = mesh::closed_manifold_problem(s.mesh.vertices, s.mesh.triangles))
        throw Error(path + ": the skin mesh must be a closed manifold: " + *problem);
    }
    derive_layers(scene, rig, rest, s);
  }
  const long n = s.mesh.vertices.rows();
  for (const auto& pin : scene.pins) {
    const int j = sk.find(pin.joint);
    const Vec3 c = rest[size_t(j)].translation();
    for (long i = 0; i < n; ++i) {
      const Vec3 p = s.mesh.vertices.row(i);
      if ((p - c).norm() <= pin.radius) {
        s.pin_link[i] = j;
        s.pin_local.row(i) = (rest[size_t(j)].inverse() * p).transpose();
      }
    }
  }
  rig.anchor_blend = blend_anchors(sk, rest, s, scene.tissue.joint_blend, scene.tissue.joint_gap);
  report_progress(progress, 1.0, "rig ready");
  return rig;
}

}  // namespace

}  // namespace leman::model
