// Google Benchmark binary for the hot paths (not part of the test run; never fails on time):
//   build/tests/leman_benchmarks [--benchmark_filter=...]
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <utility>

#include "implicit/sculpt.h"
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

// One sculpt stroke (add, 1 cm brush at the muscle's outer side), as the modeler applies on a
// drag: the stroke on the level set, its rebuild as a signed distance and its block table;
// averaged over the arm's muscles.
void BM_SculptStroke(benchmark::State& state) {
  const Arm& a = arm();
  size_t m = 0;
  for (auto _ : state) {
    const implicit::LevelSet& ls = a.rig.muscle_sets[m];
    const Box3 s = ls.surface_bounds();
    const Vec3 mid = 0.5 * (s.min + s.max);
    implicit::BrushStroke stroke;
    stroke.centre = Vec3(s.max.x() - ls.voxel_size(), mid.y(), mid.z());
    stroke.radius = 0.01;
    stroke.strength = 0.5;
    const implicit::LevelSet out = implicit::sculpt(ls, stroke);
    benchmark::DoNotOptimize(out.voxel_size());
    m = (m + 1) % a.rig.muscle_sets.size();
  }
}
BENCHMARK(BM_SculptStroke)->Unit(benchmark::kMillisecond);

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
// counters: the vertex count, steps per second, and the forces / solve / constraints split of
// a step in ms.
void BM_SkinAnimated(benchmark::State& state) {
  const Arm& a = arm_at(int(state.range(0)));
  const auto& s = a.scene;
  const double dt = 1.0 / 60;
  model::SkinSim sim(a.rig, s.simulation, dt);
  auto joints = s.skeleton.forward(model::evaluate(s.skeleton, s.animation, 0.0, &s.pose));
  auto muscles = a.rig.muscles_at(joints);
  sim.reset(joints, muscles);
  double forces = 0, solve = 0, constraints = 0;
  long steps = 0;
  for (auto _ : state) {
    const double t = std::fmod(double(steps) * dt, std::max(s.animation.duration(), dt));
    joints = s.skeleton.forward(model::evaluate(s.skeleton, s.animation, t, &s.pose));
    muscles.set_transforms(a.rig.muscle_transforms(joints));
    const model::StepReport rep = sim.step(joints, muscles);
    forces += rep.ms_forces;
    solve += rep.ms_solve;
    constraints += rep.ms_constraints;
    ++steps;
  }
  const double per = 1.0 / double(std::max(steps, 1L));
  state.counters["vertices"] = double(a.rig.skin.mesh.vertices.rows());
  state.counters["steps_per_second"] = benchmark::Counter(double(steps), benchmark::Counter::kIsRate);
  state.counters["forces_ms"] = forces * per;
  state.counters["solve_ms"] = solve * per;
  state.counters["constraints_ms"] = constraints * per;
}
BENCHMARK(BM_SkinAnimated)->ArgName("thousands")->Arg(5)->Arg(20)->Arg(100)->UseRealTime()->Unit(benchmark::kMillisecond);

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
