// Google Benchmark binary for the hot paths (not part of the test run; never fails on time):
//   build/tests/leman_benchmarks [--benchmark_filter=...]
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include "model/rig.h"
#include "model/scene_io.h"
#include "model/skin_sim.h"

using namespace leman;

namespace {

struct Arm {
  model::Scene scene;
  model::Rig rig;
  Arm() : scene(model::load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json")),
          rig(model::build_rig(scene)) {}
};

const Arm& arm() {
  static const Arm a;
  return a;
}

// Value + gradient of the muscle union at the skin vertices; arg = thread count.
void BM_UnionQuery(benchmark::State& state) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(state.range(0)));
  const Arm& a = arm();
  const auto joints = a.scene.skeleton.forward(a.scene.skeleton.rest_pose());
  const implicit::UnionQuery u = a.rig.muscles_at(joints);
  VecX d;
  Positions g;
  VecXi w;
  for (auto _ : state) {
    u.query(a.rig.skin.mesh.vertices, d, g, w);
    benchmark::DoNotOptimize(d.data());
  }
  state.SetItemsProcessed(state.iterations() * a.rig.skin.mesh.vertices.rows());
}
BENCHMARK(BM_UnionQuery)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);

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

}  // namespace

BENCHMARK_MAIN();
