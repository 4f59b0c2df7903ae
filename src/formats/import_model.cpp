#include "formats/import_model.h"

#include "core/files.h"
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <thread>

#include "core/error.h"
#include "document/scene_io.h"
#include "document/skin_layers.h"
#include "formats/assimp_read.h"
#include "formats/auto_muscles.h"
#include "formats/model_skin.h"
#include "mesh/remesh.h"
#include "mesh/untangle.h"

namespace leman::model {
namespace {

using Clock = std::chrono::steady_clock;

constexpr double kMaxImportTriangles = 60'000;  // the skin an import makes, at most

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Test hook: makes the reading child misbehave as a damaged file could (see read_model).
std::string injected_fault() {
  const char* f = std::getenv("LEMAN_IMPORT_FAULT");
  if (!f || !*f) return "";
  const std::string fault = f;
  if (fault == "crash") std::raise(SIGSEGV);
  if (fault == "abort") std::abort();
  if (fault == "hang")
    for (;;) std::this_thread::sleep_for(std::chrono::seconds(1));
  if (fault == "spin")
    for (volatile unsigned long i = 0;; i = i + 1) {
    }
  if (fault == "alloc") {
    std::vector<std::unique_ptr<char[]>> hog;
    for (;;) {
      hog.emplace_back(new char[64 << 20]);
      std::memset(hog.back().get(), 1, 64 << 20);
    }
  }
  if (fault == "garbage") return "not a model";
  return "";
}

// Median distance from the mesh's vertices (at most 20 000 of them, evenly picked) to the nearest
// bone segment (a joint's parent to it) or joint: how thick the figure is about its skeleton.
double median_bone_distance(const Skeleton& sk, const Positions& v) {
  const std::vector<Iso3> rest = sk.forward(sk.rest_pose());
  const long step = std::max<long>(1, v.rows() / 20000);
  std::vector<double> d;
  for (long i = 0; i < v.rows(); i += step) {
    const Vec3 p = v.row(i);
    double best = 1e300;
    for (size_t j = 0; j < sk.joints.size(); ++j) {
      const Vec3 b = rest[j].translation();
      best = std::min(best, (p - b).squaredNorm());
      const int parent = sk.joints[j].parent;
      if (parent < 0) continue;
      const Vec3 a = rest[size_t(parent)].translation();
      const Vec3 ab = b - a;
      const double t = ab.squaredNorm() > 0 ? std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0) : 0.0;
      best = std::min(best, (p - (a + t * ab)).squaredNorm());
    }
    d.push_back(std::sqrt(best));
  }
  std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
  return d[d.size() / 2];
}

// Voxel, skin edge and fat in proportion to the figure: its largest extent and how far its
// surface lies from its bones (a 1.8 m human: 9 mm voxels, 2 cm edges, 6 mm fat), the skin
// edge no shorter than gives about 10 000 triangles.
void size_settings(double size, double bone_distance, double area, Scene& s) {
  const double r = std::max(bone_distance, size / 100);
  s.implicit.voxel_size = std::clamp(std::min(size / 200, r / 4), 1e-4, 1.0);
  s.fat.thickness = std::clamp(std::min(size / 300, r / 6), 0.0, 0.5);
  const double edge = std::max(std::min(size / 90, r / 2), std::sqrt(2.7 * area / 10000));
  s.skin.edge_length = std::clamp(edge, 1e-4, 1.0);
}

}  // namespace

ModelFile read_model(const std::string& path, const SandboxLimits& limits, const ModelBudget& budget) {
  check_regular_file(path);
  const std::string bytes = run_sandboxed(
      [&path]() -> std::string {
        std::string fault = injected_fault();
        if (!fault.empty()) return fault;
        return model_bytes(read_model_with_assimp(path));
      },
      limits, path);
  return parse_model_bytes(bytes, path, budget);
}

std::string size_warning(double size, double scale) {
  if (size >= 0.05 && size <= 20) return "";
  char buf[200];
  std::snprintf(buf, sizeof buf, "the character is %.4g m across (outside 0.05-20 m): --scale %.4g would make it 1.7 m",
                size, scale * 1.7 / std::max(size, 1e-300));
  return buf;
}

ImportedModel import_model(const std::string& path, const ModelImport& opt) {
  check(opt.scale >= 0 && std::isfinite(opt.scale), path + ": --scale must be a positive number of metres per unit");
  ImportedModel out;
  auto t0 = Clock::now();
  report_progress(opt.progress, 0.0, "reading " + path);
  const ModelFile file = read_model(path, opt.limits, opt.budget);
  out.read_ms = ms_since(t0);
  out.scale = opt.scale > 0 ? opt.scale : file.unit_scale > 0 ? file.unit_scale : 1.0;
  out.scale_source = opt.scale > 0 ? "--scale" : file.unit_scale > 0 ? file.unit_source : "none in the file: metres assumed";
  out.animations = model_animations(file);
  try {
    out.animation = opt.animation.empty() ? (file.animations.empty() ? -1 : 0) : find_model_animation(file, opt.animation);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  ModelRig rig;
  try {
    rig = rig_from_model(file, {out.scale, out.animation, opt.key_rate});
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  out.warnings = rig.warnings;
  out.placement = rig.placement;
  out.source = rig.mesh;
  out.source_problem = mesh::closed_manifold_problem(rig.mesh.vertices, rig.mesh.triangles);
  Box3 box;
  for (long i = 0; i < rig.mesh.vertices.rows(); ++i) box.extend(Vec3(rig.mesh.vertices.row(i)));
  out.size = (box.max - box.min).maxCoeff();
  out.height = box.max.y() - box.min.y();
  check(out.size > 0, path + ": the mesh has no extent");
  check(out.size >= 1e-3, path + ": the character is " + std::to_string(out.size) + " m across; " +
                              size_warning(out.size, out.scale));
  if (const std::string w = size_warning(out.size, out.scale); !w.empty()) out.warnings.push_back(w);
  Scene& s = out.scene;
  s.skeleton = rig.skeleton;
  s.animation = rig.animation;
  out.bone_distance = median_bone_distance(s.skeleton, rig.mesh.vertices);
  const double area = mesh::surface_area(rig.mesh.vertices, rig.mesh.triangles);
  size_settings(out.size, out.bone_distance, area, s);
  // The scene's largest skin edge is 1 m: a figure hundreds of metres across needs --scale.
  if (const double tris = mesh::remesh_triangle_estimate(area, s.skin.edge_length); tris > kMaxImportTriangles)
    throw Error(path + ": the skin of this " + std::to_string(out.size) + " m character would have about " +
                std::to_string(long(std::min(tris, 1e18))) + " triangles at the largest skin edge (1 m); " + size_warning(out.size, out.scale));
  s.pose = s.skeleton.rest_pose();
  // The skin: closed, remeshed, tied to the joints the file's weights give.
  t0 = Clock::now();
  report_progress(opt.progress, 0.3, "skin");
  ClosedSkinOptions co;
  co.edge_length = s.skin.edge_length;
  co.keep_mesh = opt.keep_mesh;
  co.max_faces = opt.max_wrap_faces;
  // Gaps between parts narrower than alpha are sealed over: a quarter of the limbs' thickness.
  co.wrap_alpha = opt.wrap_alpha > 0 ? opt.wrap_alpha
                                     : std::min(co.edge_length / 1.3, std::max(out.bone_distance, out.size / 100) / 4);
  ClosedSkin closed;
  try {
    closed = closed_skin(rig.mesh, co);
  } catch (const Error& e) {
    throw Error(path + ": making a closed skin: " + e.what());
  }
  out.skin_how = closed.how;
  const double inset = closed.wrapped ? 2 * closed.offset : 0.05 * co.edge_length;
  if (closed.wrapped) {
    int cuts = 0;
    for (int round = 0, c = 1; round < 3 && c > 0; ++round)  // remeshing may leave a contact behind
      cuts += c = cut_contacts(closed.mesh, rig.mesh, rig.weights, s.skeleton, co.edge_length, inset);
    if (cuts > 0) out.skin_how += "; " + std::to_string(cuts) + " holes closed where the wrap joined parts far apart in the skeleton";
  }
  {
    // A cap filled across a cut contact (or a remesh in a narrow gap) may pass through the skin
    // facing it: the crossing parts withdraw into their own side.
    mesh::UntangleOptions uo;
    uo.step = 0.05 * co.edge_length;
    const mesh::UntangleReport u = mesh::untangle(closed.mesh, uo);
    if (u.pairs_before > 0 && u.pairs_after == 0) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "; %d crossing triangle pairs separated (%d vertices moved, at most %.3g m)",
                    u.pairs_before, u.vertices_moved, u.largest_move);
      out.skin_how += buf;
    } else if (u.pairs_after > 0) {
      out.warnings.push_back("the skin passes through itself at " + std::to_string(u.pairs_after) +
                             " triangle pairs that could not be separated");
    }
  }
  if (closed.parts_dropped > 0)
    out.warnings.push_back(std::to_string(closed.parts_dropped) + " separate part(s) of the mesh lie apart from the body and are left out of the skin");
  auto layers = std::make_shared<SkinRest>(skin_layers_from_weights(s, rig.mesh, rig.weights, closed.mesh, inset));
  out.skin_ms = ms_since(t0);
  // The muscles, fitted inside that skin.
  t0 = Clock::now();
  report_progress(opt.progress, 0.7, "muscles");
  if (opt.muscles) {
    MuscleFitOptions mo;
    mo.fat = s.fat.thickness;
    mo.voxel = s.implicit.voxel_size;
    MuscleFitReport rep;
    s.muscles = fit_muscles(s.skeleton, *layers, rig.mesh, rig.weights, mo, &rep);
    out.rigid_muscles = rep.rigid;
    out.spanning_muscles = rep.spanning;
    out.skipped_joints = rep.skipped;
  }
  out.muscle_ms = ms_since(t0);
  out.fit = mesh::distance_to_surface(layers->mesh.vertices, mesh::ClosestPoint(rig.mesh.vertices, rig.mesh.triangles));
  s.skin.source = "layers";
  s.skin_layers = layers;
  // Through the scene reader and the layers' own reader: what is saved loads back.
  const std::string what = "import-model (" + path + ")";
  Scene checked = parse_scene(scene_to_json(s), what, "", false);
  checked.skin_layers = std::make_shared<const SkinRest>(
      skin_layers_from_ply(skin_layers_ply(*layers, checked.skeleton), checked.skeleton, what));
  out.scene = std::move(checked);
  report_progress(opt.progress, 1.0, "done");
  return out;
}

}  // namespace leman::model
