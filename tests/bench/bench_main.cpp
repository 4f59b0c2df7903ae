// Google Benchmark binary for the hot paths (not part of the test run; never fails on time):
//   build/tests/leman_benchmarks [--benchmark_filter=...]
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "implicit/chunk_mesh.h"
#include "implicit/sculpt_session.h"
#include "implicit/superquadric.h"
#include "mesh/alpha_wrap.h"
#include "mesh/picker.h"
#include "mesh/remesh.h"
#include "mesh/self_intersections.h"
#include "document/refine.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "sim/skin_sim.h"
#include "sim/sparse_solve.h"
#include "tests/mesh/shapes.h"

using namespace leman;

namespace {

struct Arm {
  model::Scene scene;
  model::Rig rig;
  Arm() : Arm(model::load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json")) {}
  explicit Arm(model::Scene s) : scene(std::move(s)), rig(model::build_rig(scene)) {}
};

const Arm& arm() {
  static const Arm a;
  return a;
}

// The arm with its skin re-meshed to about `thousands` thousand vertices, as `leman bench sim
// --vertices` does it; each size built once.
const Arm& arm_at(int thousands) {
  static std::map<int, std::unique_ptr<Arm>> made;
  auto& a = made[thousands];
  if (a) return *a;
  const Arm& base = arm();
  model::RefineOptions ro;
  ro.edge_length = model::edge_length_for_vertices(base.rig.skin.mesh, 1000L * thousands);
  a = std::make_unique<Arm>(model::refine_scene(base.scene, base.rig, ro));
  return *a;
}

// Value + gradient of the muscle union at the skin vertices; args = thread count, and 1 for
// the four-wide kernel (when the processor has AVX2) or 0 for one point at a time.
void BM_UnionQuery(benchmark::State& state) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(state.range(0)));
  const Arm& a = arm();
  const auto joints = a.scene.skeleton.forward(a.scene.skeleton.rest_pose());
  implicit::UnionQuery u = a.rig.muscles_at(joints);
  u.set_wide(state.range(1) != 0);
  if (state.range(1) != 0 && !u.wide()) state.SkipWithError("the processor has no AVX2");
  VecX d;
  Positions g;
  VecXi w;
  for (auto _ : state) {
    u.query(a.rig.skin.mesh.vertices, d, g, w);
    benchmark::DoNotOptimize(d.data());
  }
  state.SetItemsProcessed(state.iterations() * a.rig.skin.mesh.vertices.rows());
}
BENCHMARK(BM_UnionQuery)->Args({1, 1})->Args({2, 1})->Args({1, 0})->Args({2, 0})->Unit(benchmark::kMicrosecond);

// Re-polygonising one muscle for display and picking, as the modeler does after an edit of that
// muscle (a sculpt stroke, a new shape); averaged over the arm's muscles.
void BM_PolygoniseMuscle(benchmark::State& state) {
  const Arm& a = arm();
  Positions v;
  Triangles t;
  size_t m = 0;
  long triangles = 0;
  for (auto _ : state) {
    a.rig.muscle_sets[m].polygonise(v, t);
    triangles += t.rows();
    m = (m + 1) % a.rig.muscle_sets.size();
  }
  state.counters["triangles"] = benchmark::Counter(double(triangles) / double(state.iterations()));
}
BENCHMARK(BM_PolygoniseMuscle)->Unit(benchmark::kMillisecond);

// --- Sculpting: a biceps-like muscle (superquadric of semi-axes 0.14, 0.035, 0.035 m) at the
// arm's 3 mm voxels and band (5 mm of fat and four voxels), a 2 cm brush at strength 0.5.

const implicit::LevelSet& sculpt_muscle() {
  static const implicit::LevelSet ls = [] {
    const implicit::Superquadric s{Vec3(0.14, 0.035, 0.035), 1, 1};
    Box3 b;
    b.extend(-s.axes);
    b.extend(s.axes);
    return implicit::LevelSet::from_field(
        [s](const Vec3& p) { return implicit::radial_distance(s, p); }, b,
        {0.003, 0.005 + 4 * 0.003});
  }();
  return ls;
}

const implicit::Brush kSculptBrushes[] = {
    implicit::Brush::draw,    implicit::Brush::carve,   implicit::Brush::inflate,
    implicit::Brush::deflate, implicit::Brush::smooth,  implicit::Brush::flatten,
    implicit::Brush::pinch,   implicit::Brush::crease,  implicit::Brush::grab,
    implicit::Brush::add,     implicit::Brush::subtract};

implicit::BrushSettings sculpt_brush(implicit::Brush brush) {
  implicit::BrushSettings b;
  b.brush = brush;
  b.radius = 0.02;
  b.strength = 0.5;
  return b;
}

// 200 dabs over the muscle's upper side: back and forth along its length at five angles around
// its axis (the dabs snap onto the surface). For grab: ten grabs of 20 dabs each, the pointer
// lifting 1 cm from a point of that path.
std::vector<std::vector<implicit::Dab>> sculpt_strokes(implicit::Brush brush) {
  const auto on_surface = [](double x, double angle) {
    const double r = 0.035 * std::sqrt(std::max(0.0, 1 - (x / 0.14) * (x / 0.14)));
    return Vec3(x, r * std::cos(angle), r * std::sin(angle));
  };
  std::vector<Vec3> path;
  for (int pass = 0; pass < 5; ++pass) {
    const double angle = -0.6 + 0.3 * pass;
    for (int i = 0; i <= 20; ++i) {
      const double x = -0.09 + 0.18 * (pass % 2 ? 20 - i : i) / 20.0;
      path.push_back(on_surface(x, angle));
    }
  }
  std::vector<implicit::Dab> dabs = implicit::lay_dabs(path, sculpt_brush(brush).spacing * 0.02);
  dabs.resize(200);
  if (brush != implicit::Brush::grab) return {dabs};
  std::vector<std::vector<implicit::Dab>> grabs;
  for (int g = 0; g < 10; ++g) {
    const Vec3 start = dabs[size_t(20 * g)].centre;
    const Vec3 up = 0.01 * Vec3(0, start.y(), start.z()).normalized();
    std::vector<implicit::Dab> stroke;
    for (int i = 0; i < 20; ++i) stroke.push_back({start + up * (i / 19.0), up * (i / 19.0), 1.0});
    grabs.push_back(stroke);
  }
  return grabs;
}

// One dab as the modeler applies it while dragging: the dab on the session's grid, then a
// snapshot published for the simulation (the union query's block table patched); arg: the
// brush. With `mesh`, also the muscle's mesh re-made where the dab changed it (the blocks it
// touched re-meshed, the whole mesh assembled). Each stroke runs in a fresh session, set up
// untimed.
void sculpt_dabs(benchmark::State& state, bool mesh) {
  const implicit::Brush brush = kSculptBrushes[state.range(0)];
  const implicit::LevelSet& muscle = sculpt_muscle();
  const auto strokes = sculpt_strokes(brush);
  std::unique_ptr<implicit::SculptSession> session;
  std::unique_ptr<implicit::ChunkedMesh> chunks;
  size_t stroke = 0, next = 0;
  long written = 0, dabs = 0, meshed = 0;
  Positions v;
  Triangles t;
  for (auto _ : state) {
    if (!session || next == strokes[stroke].size()) {
      state.PauseTiming();
      if (session) stroke = (stroke + 1) % strokes.size();
      session = std::make_unique<implicit::SculptSession>(muscle);
      if (mesh) chunks = std::make_unique<implicit::ChunkedMesh>(muscle);
      session->begin_stroke(sculpt_brush(brush));
      next = 0;
      state.ResumeTiming();
    }
    const long before = session->voxels_written();
    session->dab(strokes[stroke][next++]);
    const implicit::LevelSet snapshot = session->publish();
    if (mesh) {
      chunks->update(snapshot, session->take_change());
      chunks->assemble(v, t);
      meshed += long(chunks->last_meshed());
    }
    written += session->voxels_written() - before;
    ++dabs;
  }
  state.counters["voxels_per_dab"] = double(written) / double(std::max(dabs, 1L));
  if (mesh) {
    state.counters["blocks_meshed"] = double(meshed) / double(std::max(dabs, 1L));
    state.counters["triangles"] = double(t.rows());
  }
}

void BM_SculptDab(benchmark::State& state) { sculpt_dabs(state, false); }
void BM_SculptDabMesh(benchmark::State& state) { sculpt_dabs(state, true); }

// A whole stroke of 200 dabs (grab: ten strokes of 20), each followed by a snapshot, from a
// fresh session (its set-up timed too) to the stroke's last snapshot; arg: the brush.
void BM_SculptStroke(benchmark::State& state) {
  const implicit::Brush brush = kSculptBrushes[state.range(0)];
  const auto strokes = sculpt_strokes(brush);
  for (auto _ : state) {
    implicit::SculptSession session(sculpt_muscle());
    for (const auto& stroke : strokes) {
      session.begin_stroke(sculpt_brush(brush));
      for (const implicit::Dab& d : stroke) {
        session.dab(d);
        benchmark::DoNotOptimize(session.publish().voxel_size());
      }
      session.end_stroke();
    }
  }
}

// The brushes by name: BM_SculptDab/draw, ...
const bool sculpt_benchmarks_registered = [] {
  for (size_t i = 0; i < std::size(kSculptBrushes); ++i) {
    const std::string name = implicit::brush_name(kSculptBrushes[i]);
    benchmark::RegisterBenchmark(("BM_SculptDab/" + name).c_str(), BM_SculptDab)
        ->Arg(long(i))
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_SculptDabMesh/" + name).c_str(), BM_SculptDabMesh)
        ->Arg(long(i))
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_SculptStroke/" + name).c_str(), BM_SculptStroke)
        ->Arg(long(i))
        ->Unit(benchmark::kMillisecond);
  }
  return true;
}();

// One skin step of the default character with its muscles, at the frame rate's sub-step.
void BM_SkinStep(benchmark::State& state) {
  const Arm& a = arm();
  const auto& s = a.scene;
  model::SkinSim sim(a.rig, s.simulation, 1.0 / (s.simulation.fps * s.simulation.substeps));
  auto joints = s.skeleton.forward(model::evaluate(s.skeleton, s.animation, 0.9, &s.pose));
  auto muscles = a.rig.muscles_at(joints);
  sim.reset(joints, muscles);
  for (auto _ : state) benchmark::DoNotOptimize(sim.step(joints, muscles).residual);
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SkinStep)->Unit(benchmark::kMillisecond);

// Skin steps at 1/60 s through the default animation, with the real muscles and reaction
// constraints, the arm re-meshed to about 5 000, 20 000 or 100 000 vertices (arg: thousands);
// with `self_collision`, the skin's self-collision on too (at the default thickness: 1 mm or
// 0.3 of the mean edge, as arm_flex.json has it). Counters: the vertex count, steps per second,
// and the forces / solve / constraints / self split of a step in ms (self 0 when off).
void skin_animated(benchmark::State& state, bool self_collision) {
  const Arm& a = arm_at(int(state.range(0)));
  const auto& s = a.scene;
  const double dt = 1.0 / 60;
  model::SimSettings settings = s.simulation;
  settings.self_collision = self_collision;
  model::SkinSim sim(a.rig, settings, dt);
  auto joints = s.skeleton.forward(model::evaluate(s.skeleton, s.animation, 0.0, &s.pose));
  auto muscles = a.rig.muscles_at(joints);
  sim.reset(joints, muscles);
  double forces = 0, solve = 0, constraints = 0, self = 0;
  long steps = 0;
  for (auto _ : state) {
    const double t = std::fmod(double(steps) * dt, std::max(s.animation.duration(), dt));
    joints = s.skeleton.forward(model::evaluate(s.skeleton, s.animation, t, &s.pose));
    muscles.set_transforms(a.rig.muscle_transforms(joints));
    const model::StepReport rep = sim.step(joints, muscles);
    forces += rep.ms_forces;
    solve += rep.ms_solve;
    constraints += rep.ms_constraints;
    self += rep.ms_self;
    ++steps;
  }
  const double per = 1.0 / double(std::max(steps, 1L));
  state.counters["vertices"] = double(a.rig.skin.mesh.vertices.rows());
  state.counters["steps_per_second"] = benchmark::Counter(double(steps), benchmark::Counter::kIsRate);
  state.counters["forces_ms"] = forces * per;
  state.counters["solve_ms"] = solve * per;
  state.counters["constraints_ms"] = constraints * per;
  state.counters["self_ms"] = self * per;
}

void BM_SkinAnimated(benchmark::State& state) { skin_animated(state, false); }
void BM_SkinAnimatedSelfCollision(benchmark::State& state) { skin_animated(state, true); }
BENCHMARK(BM_SkinAnimated)->ArgName("thousands")->Arg(5)->Arg(20)->Arg(100)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SkinAnimatedSelfCollision)
    ->ArgName("thousands")
    ->Arg(5)
    ->Arg(20)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// The skin's global step alone: one prefactored solve for three right-hand sides, for the system
// of a closed triangulated surface (a torus grid, stretch edges and bending pairs, as the
// simulation builds it) of about 20 000 or 92 000 vertices; args = thread count, vertices in
// thousands, and whether the factor may go to half precision (it does on this system where the
// processor has F16C: the counter half_precision says).
model::Prefactored3& torus_solver(int thousands, bool allow_half) {
  static std::map<std::pair<int, bool>, std::unique_ptr<model::Prefactored3>> made;
  auto& solver = made[{thousands, allow_half}];
  if (solver) return *solver;
  const int R = thousands >= 50 ? 320 : 160, C = thousands >= 50 ? 288 : 128, n = R * C;
  const auto at = [&](int i, int j) { return ((i + R) % R) * C + (j + C) % C; };
  std::vector<Eigen::Triplet<double>> t;
  const auto spring = [&](int a, int b, double w) {
    t.emplace_back(a, a, w);
    t.emplace_back(b, b, w);
    t.emplace_back(a, b, -w);
    t.emplace_back(b, a, -w);
  };
  for (int i = 0; i < R; ++i)
    for (int j = 0; j < C; ++j) {
      const int v = at(i, j);
      t.emplace_back(v, v, 10.0);  // mass over the time step squared
      spring(v, at(i + 1, j), 1.0);
      spring(v, at(i, j + 1), 1.0);
      spring(v, at(i + 1, j + 1), 1.0);
      spring(v, at(i + 2, j + 1), 0.1);
      spring(v, at(i + 1, j + 2), 0.1);
      spring(v, at(i + 1, j - 1), 0.1);
    }
  Eigen::SparseMatrix<double> A(n, n);
  A.setFromTriplets(t.begin(), t.end());
  solver = std::make_unique<model::Prefactored3>();
  solver->factorize(A, allow_half);
  return *solver;
}

void BM_SkinSolve(benchmark::State& state) {
  model::Prefactored3& solver = torus_solver(int(state.range(1)), state.range(2) != 0);
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(state.range(0)));
  Positions b(solver.size(), 3), x;
  for (long i = 0; i < b.rows(); ++i) b.row(i) << std::sin(0.1 * double(i)), std::cos(0.07 * double(i)), 1.0;
  for (auto _ : state) {
    solver.solve(b, x);
    benchmark::DoNotOptimize(x.data());
  }
  state.counters["factor_entries"] = double(solver.factor_nonzeros());
  state.counters["stored_entries"] = double(solver.stored_entries());
  state.counters["half_precision"] = solver.half_precision() ? 1 : 0;
}
BENCHMARK(BM_SkinSolve)
    ->ArgNames({"threads", "thousands", "half"})
    ->ArgsProduct({{1, 2}, {20, 92}, {0, 1}})
    ->Unit(benchmark::kMillisecond);

// A pick on a ~100 000-triangle deforming mesh, refit included (the skin changes every frame).
void BM_PickWithRefit(benchmark::State& state) {
  const int n = 224;  // 2 * 224^2 = 100 352 triangles
  Positions v((n + 1) * (n + 1), 3);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) v.row(j * (n + 1) + i) << double(i) / n, double(j) / n, 0.0;
  Triangles f(2 * n * n, 3);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i;
      f.row(2 * (j * n + i)) << a, a + 1, a + n + 2;
      f.row(2 * (j * n + i) + 1) << a, a + n + 2, a + n + 1;
    }
  mesh::Picker picker;
  const int id = picker.add_mesh(v, f, true);
  picker.pick(Vec3(0.5, 0.5, 1), Vec3(0, 0, -1));
  double phase = 0;
  for (auto _ : state) {
    phase += 0.01;
    v.col(2).setConstant(0.01 * std::sin(phase));
    picker.update(id, v);
    benchmark::DoNotOptimize(picker.pick(Vec3(0.37, 0.61, 1), Vec3(0, 0, -1)));
  }
  state.counters["triangles"] = double(f.rows());
}
BENCHMARK(BM_PickWithRefit)->Unit(benchmark::kMillisecond);

// A unit sphere re-meshed to about `faces` triangles (valence-6 triangles of even size, like a
// re-meshed skin); each size built once.
const mesh::TriMesh& remeshed_sphere(int faces) {
  static std::map<int, mesh::TriMesh> made;
  auto it = made.find(faces);
  if (it != made.end()) return it->second;
  const mesh::TriMesh base = mesh::shapes::sphere(4);
  mesh::RemeshOptions ro;
  ro.edge_length = std::sqrt(2.7 * 4 * M_PI / faces);  // faces ~ 2.7 area / L^2 (remesh.h)
  ro.equalise_rounds = 0;
  mesh::TriMesh m = mesh::isotropic_remesh(base, ro);
  ro.edge_length *= std::sqrt(double(m.triangles.rows()) / faces);  // one correction
  return made[faces] = mesh::isotropic_remesh(base, ro);
}

// The exact self-intersection test of a skin frame (run on every baked frame); args =
// triangles, threads.
void BM_SelfIntersections(benchmark::State& state) {
  const mesh::TriMesh& m = remeshed_sphere(int(state.range(0)));
  mesh::SelfIntersectionOptions o;
  o.threads = int(state.range(1));
  size_t pairs = 0;
  for (auto _ : state) {
    pairs = mesh::find_self_intersections(m.vertices, m.triangles, o).count();
    benchmark::DoNotOptimize(pairs);
  }
  state.counters["triangles"] = double(m.triangles.rows());
  state.counters["pairs"] = double(pairs);
}
BENCHMARK(BM_SelfIntersections)
    ->ArgNames({"faces", "threads"})
    ->ArgsProduct({{10000, 100000}, {1, 2}})
    ->Unit(benchmark::kMillisecond);

// Alpha wrap of an open limb-sized ellipsoid of ~10k triangles (every 50th removed) at the
// toolchain notes' setting: alpha = bbox diagonal / 100, offset = diagonal / 600.
void BM_AlphaWrap(benchmark::State& state) {
  mesh::TriMesh limb = remeshed_sphere(10000);
  limb.vertices.col(0) *= 0.05;
  limb.vertices.col(1) *= 0.05;
  limb.vertices.col(2) *= 0.2;
  limb = mesh::shapes::without(limb, [](long t) { return t % 50 == 0; });
  const double diagonal =
      (limb.vertices.colwise().maxCoeff() - limb.vertices.colwise().minCoeff()).norm();
  mesh::WrapOptions o;
  o.alpha = diagonal / 100;
  o.offset = diagonal / 600;
  long faces = 0;
  for (auto _ : state) {
    faces = mesh::alpha_wrap(limb.vertices, limb.triangles, o).triangles.rows();
    benchmark::DoNotOptimize(faces);
  }
  state.counters["input_triangles"] = double(limb.triangles.rows());
  state.counters["triangles"] = double(faces);
}
BENCHMARK(BM_AlphaWrap)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
