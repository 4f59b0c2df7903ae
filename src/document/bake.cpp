#include "document/bake.h"

#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/files.h"
#include "document/json_node.h"
#include "mesh/closest.h"
#include "mesh/obj_io.h"
#include "mesh/ply_io.h"
#include "document/scene_io.h"

#include <cstring>
#include <unistd.h>

namespace leman::model {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

void make_dirs(const std::string& dir) {
  std::string cur;
  for (size_t i = 0; i <= dir.size(); ++i) {
    if (i == dir.size() || dir[i] == '/') {
      if (!cur.empty() && cur != "/") {
        if (::mkdir(cur.c_str(), 0755) != 0 && errno != EEXIST)
          throw Error(dir + ": cannot create directory '" + cur + "'");
      }
    }
    if (i < dir.size()) cur += dir[i];
  }
  struct stat st {};
  check(::stat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode), dir + ": not a directory");
}

std::string frame_name(int f) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "skin_%04d.obj", f);
  return buf;
}

// resume.bin: "LEMANRS1", the scene's fingerprint, fps, frames, next frame, vertex and muscle
// counts, then x, v, anchors_prev (doubles) and each muscle's previous 3x4 placement.
uint64_t fingerprint(const Scene& scene) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a of the scene as saved
  for (unsigned char c : scene_to_json(scene)) h = (h ^ c) * 1099511628211ull;
  return h;
}

template <class T>
void put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

void put_matrix(std::string& out, const Positions& m) {
  out.append(reinterpret_cast<const char*>(m.data()), size_t(m.size()) * sizeof(double));
}

void write_resume(const std::string& dir, const Scene& scene, double fps, int frames, int next, const SimState& st) {
  std::string out = "LEMANRS1";
  put(out, fingerprint(scene));
  put(out, fps);
  put(out, int32_t(frames));
  put(out, int32_t(next));
  put(out, int64_t(st.x.rows()));
  put(out, int64_t(st.muscles_prev.size()));
  put_matrix(out, st.x);
  put_matrix(out, st.v);
  put_matrix(out, st.anchors_prev);
  for (const auto& a : st.muscles_prev)
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) put(out, a.matrix()(r, c));
  write_file_atomic(join_path(dir, "resume.bin"), out);
}

struct Resume {
  int next = 0;
  SimState state;
};

Resume read_resume(const std::string& dir, const Scene& scene, double fps, int frames, long rig_vertices) {
  const std::string path = join_path(dir, "resume.bin");
  std::string b;
  try {
    b = read_file(path);
  } catch (const Error&) {
    throw Error("bake --resume: " + path + " is missing (only a bake stopped by a signal or a cancel can be resumed)");
  }
  size_t at = 0;
  auto get = [&](auto& v) {
    check(at + sizeof v <= b.size(), path + ": truncated");
    std::memcpy(&v, b.data() + at, sizeof v);
    at += sizeof v;
  };
  check(b.size() >= 8 && b.compare(0, 8, "LEMANRS1") == 0, path + ": not a LEMAN resume file");
  at = 8;
  uint64_t fp;
  double f_fps;
  int32_t f_frames, next;
  int64_t n, muscles;
  get(fp);
  get(f_fps);
  get(f_frames);
  get(next);
  get(n);
  get(muscles);
  check(fp == fingerprint(scene), "bake --resume: " + path + " belongs to another scene or an edited one");
  check(f_fps == fps && f_frames == frames, "bake --resume: the bake was started with other fps / frames");
  check(n > 0 && n < 100000000 && muscles >= 0 && muscles < 100000 && next >= 1 && next <= frames,
        path + ": bad counts");
  check(n == rig_vertices, path + ": holds " + std::to_string(n) + " vertices, the skin has " +
                               std::to_string(rig_vertices) + ": it belongs to another bake");
  check(b.size() == at + size_t(n) * 9 * sizeof(double) + size_t(muscles) * 12 * sizeof(double), path + ": truncated");
  Resume r;
  r.next = next;
  for (Positions* m : {&r.state.x, &r.state.v, &r.state.anchors_prev}) {
    m->resize(long(n), 3);
    std::memcpy(m->data(), b.data() + at, size_t(n) * 3 * sizeof(double));
    at += size_t(n) * 3 * sizeof(double);
    check(m->allFinite(), path + ": holds values that are not finite: it is damaged");
  }
  for (int64_t k = 0; k < muscles; ++k) {
    Aff3 a = Aff3::Identity();
    for (int rr = 0; rr < 3; ++rr)
      for (int c = 0; c < 4; ++c) get(a.matrix()(rr, c));
    check(a.matrix().allFinite(), path + ": holds a muscle placement that is not finite: it is damaged");
    r.state.muscles_prev.push_back(a);
  }
  return r;
}

std::vector<FrameStats> read_frame_stats(const std::string& dir, int count) {
  const std::string path = join_path(dir, "bake.json");
  nlohmann::json j;
  try {
    j = read_json_file(path);
  } catch (const Error& e) {
    throw Error("bake --resume: " + path + ": " + e.what());
  }
  check(j.contains("frames") && j["frames"].is_array() && int(j["frames"].size()) >= count,
        "bake --resume: " + path + " lists fewer frames than the resume point");
  std::vector<FrameStats> out;
  for (int f = 0; f < count; ++f) {
    const auto& e = j["frames"][size_t(f)];
    check(e.is_object(), "bake --resume: " + path + ": frames[" + std::to_string(f) + "] is not an object");
    for (const char* k : {"time", "max_penetration", "max_pinned_penetration", "max_fat_violation", "steps", "ms",
                          "ms_forces", "ms_solve", "ms_constraints", "ms_self", "ms_strain", "reference_mean_distance",
                          "reference_max_distance", "self_intersections", "surface_penetration",
                          "pinned_surface_penetration", "stretch", "still_for"})
      check(!e.contains(k) || e[k].is_number(),
            "bake --resume: " + path + ": frames[" + std::to_string(f) + "]." + k + " is not a number");
    check(!e.contains("still") || e["still"].is_boolean(),
          "bake --resume: " + path + ": frames[" + std::to_string(f) + "].still is not true or false");
    check(!e.contains("rest_motion") || e["rest_motion"].is_number() || e["rest_motion"].is_null(),
          "bake --resume: " + path + ": frames[" + std::to_string(f) + "].rest_motion is not a number");
    check(!e.contains("finite") || e["finite"].is_boolean(),
          "bake --resume: " + path + ": frames[" + std::to_string(f) + "].finite is not true or false");
    FrameStats s;
    s.time = e.value("time", 0.0);
    s.max_penetration = e.value("max_penetration", 0.0);
    s.max_pinned_penetration = e.value("max_pinned_penetration", 0.0);
    s.max_fat_violation = e.value("max_fat_violation", 0.0);
    s.steps = e.value("steps", 0);
    s.ms = e.value("ms", 0.0);
    s.ms_forces = e.value("ms_forces", 0.0);
    s.ms_solve = e.value("ms_solve", 0.0);
    s.ms_constraints = e.value("ms_constraints", 0.0);
    s.ms_self = e.value("ms_self", 0.0);
    s.ms_strain = e.value("ms_strain", 0.0);
    s.finite = e.value("finite", true);
    s.self_intersections = e.value("self_intersections", 0);
    s.surface_penetration = e.value("surface_penetration", 0.0);
    s.pinned_surface_penetration = e.value("pinned_surface_penetration", 0.0);
    s.stretch = e.value("stretch", 0.0);
    s.still = e.value("still", false);
    s.still_for = e.value("still_for", 0.0);
    s.rest_motion = e.contains("rest_motion") && e["rest_motion"].is_number() ? e["rest_motion"].get<double>() : -1.0;
    s.reference_mean = e.value("reference_mean_distance", -1.0);
    s.reference_max = e.value("reference_max_distance", -1.0);
    out.push_back(s);
  }
  return out;
}

// The joint checks of frame f (at time t) into `st`: its skin against the muscles placed for
// it, and whether the posture stayed still since the frame before (at t0, through every
// substep), with the skin's largest motion since then.
void record_checks(const Scene& scene, const Rig& rig, const implicit::UnionQuery& muscles, const Positions& x,
                   const Positions* before, double t0, double t, int substeps, const FrameStats* last,
                   FrameStats& st) {
  const FrameCheck c = check_frame(x, rig.skin.mesh.triangles, &rig.skin.pin_link, muscles);
  st.self_intersections = c.self_intersections;
  st.surface_penetration = c.surface_penetration;
  st.pinned_surface_penetration = c.pinned_surface_penetration;
  st.stretch = largest_stretch(x, rig.skin.mesh.vertices, rig.skin.mesh.triangles, &rig.skin.pin_link);
  if (!before) return;
  st.still = true;
  for (int s = 1; s <= substeps && st.still; ++s) st.still = same_posture(scene, t0, t0 + (t - t0) * s / substeps);
  if (!st.still) return;
  st.still_for = (last && last->still ? last->still_for : 0.0) + (t - t0);
  st.rest_motion = largest_motion(x, *before);
}

// Where the settle steps start: the rest pose, with the root (its translation and the DOFs of
// the skeleton's roots) already where the first frame has it.
Pose settle_start(const Skeleton& sk, const Pose& first) {
  Pose start = sk.rest_pose();
  start.root = first.root;
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    if (sk.joints[j].parent >= 0) continue;
    const long o = sk.dof_offset(int(j));
    for (size_t k = 0; k < sk.joints[j].dofs.size(); ++k) start.dofs[o + long(k)] = first.dofs[o + long(k)];
  }
  return start;
}

// The skin's rest shape is its shape at the rest pose. Put straight into a first frame that
// bends a joint, each link's skin would turn rigidly with its link, and the skin of the bent
// joints would start folded through itself, which self-collision cannot undo (it keeps a skin
// that starts free of crossings free of them). So the skin starts at rest on the rest pose, and
// the settle steps turn the joints into the first frame's pose over their first half (every
// DOF together, smoothstep) and hold it over the second half. `muscles` ends placed for the
// first frame.
void settle_into_first_pose(SkinSim& sim, const Scene& scene, const Rig& rig, implicit::UnionQuery& muscles) {
  const Skeleton& sk = scene.skeleton;
  const Pose first = evaluate(sk, scene.animation, 0.0, &scene.pose);
  const std::vector<double> acts = scene.activations_at(0.0);
  const int n = scene.simulation.settle_steps;
  const Pose start = settle_start(sk, first);
  const int turn = start.dofs == first.dofs ? 0 : n / 2;
  auto place = [&](const Pose& p) {
    const std::vector<Iso3> joints = sk.forward(p);
    muscles.set_transforms(rig.muscle_transforms(joints, &acts));
    return joints;
  };
  sim.reset(place(turn > 0 ? start : first), muscles);
  for (int i = 0; i < n; ++i) {
    Pose p = first;
    if (i < turn) {
      const double u = double(i + 1) / turn, w = u * u * (3 - 2 * u);
      p.dofs = start.dofs + w * (first.dofs - start.dofs);
    }
    sim.step(place(p), muscles);
  }
}

}  // namespace

double BakeResult::mean_step_ms() const {
  double ms = 0;
  int steps = 0;
  for (const auto& f : frames) {
    ms += f.ms;
    steps += f.steps;
  }
  return steps ? ms / steps : 0.0;
}

int default_frame_count(const Scene& scene, double fps) {
  return int(std::floor(scene.animation.duration() * fps + 1e-9)) + 1;
}

BakeResult bake(const Scene& scene, const Rig& rig, const BakeOptions& opt) {
  const auto t_start = Clock::now();
  BakeResult res;
  res.fps = opt.fps > 0 ? opt.fps : scene.simulation.fps;
  check(res.fps > 0 && res.fps <= 1000, "bake: fps must be within (0, 1000]");
  const int frames = opt.frames > 0 ? opt.frames : default_frame_count(scene, res.fps);
  check(frames <= 1000000, "bake: too many frames (" + std::to_string(frames) + ")");
  const int sub = scene.simulation.substeps;
  res.dt = 1.0 / (res.fps * sub);
  res.vertices = rig.skin.mesh.vertices.rows();
  res.triangles = rig.skin.mesh.triangles.rows();
  res.voxel_size = rig.voxel_size;
  res.reference_dir = opt.reference_dir;
  res.scene_file = opt.scene_file;
  if (!opt.reference_dir.empty())
    for (int f = 0; f < frames; ++f) {  // all there before any work
      const std::string file = join_path(opt.reference_dir, frame_name(f));
      struct stat st {};
      check(::stat(file.c_str(), &st) == 0, "bake: the reference bake has no frame " +
                                                std::to_string(f) + " (" + file + ")");
    }
  if (!opt.out_dir.empty()) make_dirs(opt.out_dir);

  const Skeleton& sk = scene.skeleton;
  auto joints_at = [&](double t) { return sk.forward(evaluate(sk, scene.animation, t, &scene.pose)); };
  const auto t_setup = Clock::now();
  SkinSim sim(rig, scene.simulation, res.dt);
  std::vector<Iso3> joints = joints_at(0.0);
  std::vector<double> acts = scene.activations_at(0.0);
  implicit::UnionQuery muscles = rig.muscles_at(joints, &acts);
  int first = 0;
  if (opt.resume) {
    check(!opt.out_dir.empty(), "bake --resume needs the output folder of the interrupted bake");
    Resume r = read_resume(opt.out_dir, scene, res.fps, frames, res.vertices);
    res.frames = read_frame_stats(opt.out_dir, r.next);
    sim.set_state(r.state);
    first = r.next;
    const double t = (first - 1) / res.fps;
    joints = joints_at(t);
    acts = scene.activations_at(t);
    muscles.set_transforms(rig.muscle_transforms(joints, &acts));
  } else {
    settle_into_first_pose(sim, scene, rig, muscles);
  }
  res.setup_ms = ms_since(t_setup);

  mesh::TriMesh out;
  out.triangles = rig.skin.mesh.triangles;
  // The skin of the frame before, for the rest motion (after a resume, the state it resumed).
  Positions previous = sim.positions();
  auto finish = [&] {
    res.total_ms = ms_since(t_start);
    if (!opt.out_dir.empty()) write_file_atomic(join_path(opt.out_dir, "bake.json"), bake_json(scene, res));
  };
  int next_frame = first;
  try {
    for (int f = first; f < frames; ++f) {
      const double t = f / res.fps;
      FrameStats st;
      st.time = t;
      if (f > 0) {
        for (int s = 1; s <= sub; ++s) {
          const double ts = (f - 1 + double(s) / sub) / res.fps;
          joints = joints_at(ts);
          acts = scene.activations_at(ts);
          muscles.set_transforms(rig.muscle_transforms(joints, &acts));
          const StepReport r = sim.step(joints, muscles);
          st.steps += 1;
          st.ms += r.ms;
          st.ms_forces += r.ms_forces;
          st.ms_solve += r.ms_solve;
          st.ms_constraints += r.ms_constraints;
          st.ms_self += r.ms_self;
          st.ms_strain += r.ms_strain;
          st.finite = st.finite && r.finite;
          st.max_penetration = std::max(st.max_penetration, r.max_penetration);
          st.max_pinned_penetration = std::max(st.max_pinned_penetration, r.max_pinned_penetration);
          st.max_fat_violation = std::max(st.max_fat_violation, r.max_fat_violation);
        }
      } else {
        const StepReport r = sim.step(joints, muscles);
        st.steps = 1;
        st.ms = r.ms;
        st.ms_forces = r.ms_forces;
        st.ms_solve = r.ms_solve;
        st.ms_constraints = r.ms_constraints;
        st.ms_self = r.ms_self;
        st.ms_strain = r.ms_strain;
        st.finite = r.finite;
        st.max_penetration = r.max_penetration;
        st.max_pinned_penetration = r.max_pinned_penetration;
        st.max_fat_violation = r.max_fat_violation;
      }
      record_checks(scene, rig, muscles, sim.positions(), f > 0 ? &previous : nullptr, f > 0 ? (f - 1) / res.fps : t, t,
                    sub, res.frames.empty() ? nullptr : &res.frames.back(), st);
      previous = sim.positions();
      if (!opt.out_dir.empty()) {
        out.vertices = sim.positions();
        if (opt.write_obj) mesh::write_obj(join_path(opt.out_dir, frame_name(f)), out);
        if (opt.write_ply) {
          mesh::PlyMesh ply;
          ply.mesh = out;
          std::string name = frame_name(f);
          name.replace(name.size() - 3, 3, "ply");
          mesh::write_ply(join_path(opt.out_dir, name), ply);
        }
      }
      if (!opt.reference_dir.empty()) {
        // Symmetric vertex-to-surface distances between this skin and the reference one.
        const mesh::TriMesh ref = mesh::read_obj(join_path(opt.reference_dir, frame_name(f)));
        const auto there = mesh::distance_to_surface(sim.positions(), mesh::ClosestPoint(ref.vertices, ref.triangles));
        const auto back = mesh::distance_to_surface(ref.vertices, mesh::ClosestPoint(sim.positions(), out.triangles));
        st.reference_mean = 0.5 * (there.mean + back.mean);
        st.reference_max = std::max(there.max, back.max);
      }
      if (opt.on_frame) opt.on_frame(f, t, sim.positions());
      res.frames.push_back(st);
      next_frame = f + 1;
      report_progress(opt.progress, double(f + 1) / frames, "frame " + std::to_string(f));
    }
  } catch (const Cancelled&) {
    finish();
    if (!opt.out_dir.empty() && next_frame > 0 && next_frame < frames)
      write_resume(opt.out_dir, scene, res.fps, frames, next_frame, sim.state());
    throw;
  }
  finish();
  if (!opt.out_dir.empty()) ::unlink(join_path(opt.out_dir, "resume.bin").c_str());
  return res;
}

std::string bake_json(const Scene& scene, const BakeResult& r) {
  nlohmann::ordered_json o;
  o["scene"] = scene.name;
  if (!r.scene_file.empty()) o["scene_file"] = r.scene_file;
  o["fps"] = r.fps;
  o["substeps"] = scene.simulation.substeps;
  o["dt"] = r.dt;
  o["iterations"] = scene.simulation.iterations;
  o["voxel_size"] = r.voxel_size;
  o["fat_thickness"] = scene.fat.thickness;
  o["friction"] = scene.simulation.friction;
  o["self_collision"] = scene.simulation.self_collision;
  o["vertices"] = r.vertices;
  o["triangles"] = r.triangles;
  o["frame_count"] = r.frames.size();
  o["rig_ms"] = r.rig_ms;
  o["setup_ms"] = r.setup_ms;
  o["total_ms"] = r.total_ms;
  o["mean_step_ms"] = r.mean_step_ms();
  double forces = 0, solve = 0, constraints = 0, self = 0, strain = 0;
  int steps = 0;
  for (const auto& f : r.frames) {
    forces += f.ms_forces;
    solve += f.ms_solve;
    constraints += f.ms_constraints;
    self += f.ms_self;
    strain += f.ms_strain;
    steps += f.steps;
  }
  steps = std::max(steps, 1);
  o["mean_step_breakdown_ms"] = {{"forces", forces / steps}, {"solve", solve / steps},
                                 {"constraints", constraints / steps}, {"self", self / steps},
                                 {"strain", strain / steps}};
  double worst_pen = 0, worst_pinned = 0, ref_sum = 0, ref_max = 0;
  bool finite = true;
  nlohmann::ordered_json frames = nlohmann::ordered_json::array();
  for (size_t f = 0; f < r.frames.size(); ++f) {
    const FrameStats& s = r.frames[f];
    worst_pen = std::max(worst_pen, s.max_penetration);
    worst_pinned = std::max(worst_pinned, s.max_pinned_penetration);
    finite = finite && s.finite;
    ref_sum += s.reference_mean;
    ref_max = std::max(ref_max, s.reference_max);
    frames.push_back({{"frame", f},
                      {"file", frame_name(int(f))},
                      {"time", s.time},
                      {"max_penetration", s.max_penetration},
                      {"max_pinned_penetration", s.max_pinned_penetration},
                      {"max_fat_violation", s.max_fat_violation},
                      {"steps", s.steps},
                      {"ms", s.ms},
                      {"ms_forces", s.ms_forces},
                      {"ms_solve", s.ms_solve},
                      {"ms_constraints", s.ms_constraints},
                      {"ms_self", s.ms_self},
                      {"ms_strain", s.ms_strain},
                      {"finite", s.finite},
                      {"self_intersections", s.self_intersections},
                      {"surface_penetration", s.surface_penetration},
                      {"pinned_surface_penetration", s.pinned_surface_penetration},
                      {"stretch", s.stretch},
                      {"still", s.still},
                      {"still_for", s.still_for},
                      {"rest_motion", s.rest_motion < 0 ? nlohmann::ordered_json(nullptr)
                                                        : nlohmann::ordered_json(s.rest_motion)}});
    if (!r.reference_dir.empty()) {
      frames.back()["reference_mean_distance"] = s.reference_mean;
      frames.back()["reference_max_distance"] = s.reference_max;
    }
  }
  o["max_penetration"] = worst_pen;
  o["max_pinned_penetration"] = worst_pinned;
  {
    // The joint checks over the whole bake; rest motion once a still spell has settled.
    const CheckBars bars;
    int worst_self = 0;
    double worst_surface = 0, worst_rest = 0, worst_stretch = 0;
    for (const auto& f : r.frames) {
      worst_stretch = std::max(worst_stretch, f.stretch);
      worst_self = std::max(worst_self, f.self_intersections);
      worst_surface = std::max(worst_surface, f.surface_penetration);
      if (f.still && f.still_for >= bars.settle - 1e-9) worst_rest = std::max(worst_rest, f.rest_motion);
    }
    o["max_self_intersections"] = worst_self;
    o["max_surface_penetration"] = worst_surface;
    o["max_settled_rest_motion"] = worst_rest;
    o["max_stretch"] = worst_stretch;
  }
  o["all_finite"] = finite;
  if (!r.reference_dir.empty()) {
    o["reference"] = {{"dir", r.reference_dir},
                      {"mean_distance", r.frames.empty() ? 0.0 : ref_sum / double(r.frames.size())},
                      {"max_distance", ref_max}};
  }
  o["frames"] = frames;
  return o.dump(2) + "\n";
}

}  // namespace leman::model
