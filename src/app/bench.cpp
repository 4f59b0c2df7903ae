#include "app/bench.h"
#include "app/args.h"
#include "app/subcommands.h"

#include <tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/error.h"
#include "core/files.h"
#include "document/refine.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "implicit/brush.h"
#include "implicit/chunk_mesh.h"
#include "implicit/sculpt_session.h"
#include "sim/skin_sim.h"

namespace leman::app {
namespace {

using Clock = std::chrono::steady_clock;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// A length in metres as millimetres, "0.35 mm".
std::string format_mm(double metres) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g mm", 1e3 * metres);
  return text;
}

// Value + gradient queries per second at the skin's vertices in the rest pose.
nlohmann::ordered_json bench_implicit(const model::Scene& s, const model::Rig& rig, int repeats) {
  const auto joints = s.skeleton.forward(s.skeleton.rest_pose());
  const implicit::UnionQuery muscles = rig.muscles_at(joints);
  const Positions& x = rig.skin.mesh.vertices;
  VecX d;
  Positions g;
  VecXi w;
  nlohmann::ordered_json out;
  out["points"] = x.rows();
  out["muscles"] = muscles.size();
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
    muscles.query(x, d, g, w);  // warm up
    const int inner = std::max(1, int(2e6 / double(std::max<long>(x.rows(), 1))));
    std::vector<double> rates;
    for (int r = 0; r < repeats; ++r) {
      const auto t0 = Clock::now();
      for (int i = 0; i < inner; ++i) muscles.query(x, d, g, w);
      const double sec = std::chrono::duration<double>(Clock::now() - t0).count();
      rates.push_back(double(x.rows()) * inner / sec);
    }
    out["queries_per_second_" + std::to_string(threads) + "_threads"] = median(rates);
  }
  return out;
}

// Steps per second of the skin simulation through the default animation's most demanding part.
nlohmann::ordered_json bench_sim(const model::Scene& s, const model::Rig& rig, int repeats, double dt) {
  model::SkinSim sim(rig, s.simulation, dt);
  const auto& sk = s.skeleton;
  auto joints = sk.forward(model::evaluate(sk, s.animation, 0.0, &s.pose));
  auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  const int steps = 48;
  std::vector<double> ms, forces, solve, constraints, self, strain;
  for (int r = 0; r < repeats; ++r) {
    double total = 0, f = 0, so = 0, c = 0, se = 0, st = 0;
    for (int i = 0; i < steps; ++i) {
      const double t = std::fmod((r * steps + i) * dt, std::max(s.animation.duration(), dt));
      joints = sk.forward(model::evaluate(sk, s.animation, t, &s.pose));
      muscles.set_transforms(rig.muscle_transforms(joints));
      const model::StepReport rep = sim.step(joints, muscles);
      total += rep.ms;
      f += rep.ms_forces;
      so += rep.ms_solve;
      c += rep.ms_constraints;
      se += rep.ms_self;
      st += rep.ms_strain;
    }
    ms.push_back(total / steps);
    forces.push_back(f / steps);
    solve.push_back(so / steps);
    constraints.push_back(c / steps);
    self.push_back(se / steps);
    strain.push_back(st / steps);
  }
  nlohmann::ordered_json out;
  out["vertices"] = rig.skin.mesh.vertices.rows();
  out["dt"] = dt;
  out["iterations"] = s.simulation.iterations;
  out["self_collision"] = s.simulation.self_collision;
  out["self_thickness"] = sim.self_thickness();
  out["strain_limit"] = s.simulation.strain_limit;
  out["ms_per_step"] = median(ms);
  out["steps_per_second"] = 1000.0 / median(ms);
  out["breakdown_ms"] = {{"forces", median(forces)},
                         {"solve", median(solve)},
                         {"constraints", median(constraints)},
                         {"self", median(self)},
                         {"strain", median(strain)}};
  out["factor_entries"] = sim.solver().factor_nonzeros();
  out["factor_entries_stored"] = sim.solver().stored_entries();
  out["factor_serial_fraction"] = sim.solver().serial_fraction();
  out["factor_precision"] = sim.solver().half_precision() ? "half" : "single";
  out["factor_half_difference"] = sim.solver().half_difference();
  return out;
}

// The point where the ray from `from` along unit `dir` first leaves the level set (bisection on
// its sign over the ray's length `reach`); `from` is inside.
Vec3 surface_along(const implicit::LevelSet& ls, const Vec3& from, const Vec3& dir, double reach) {
  double in = 0, out = reach;
  for (int k = 0; k < 40; ++k) {
    const double mid = 0.5 * (in + out);
    (ls.value(from + mid * dir) < 0 ? in : out) = mid;
  }
  return from + in * dir;
}

// A stroke of `count` dabs over the upper side of a muscle, in its own frame: back and forth
// along its longest axis (the middle 60 %) at five angles around it, on the surface.
std::vector<implicit::Dab> sculpt_path(const implicit::LevelSet& ls, const implicit::BrushSettings& b, size_t count) {
  const Box3 box = ls.surface_bounds();
  const Vec3 size = box.max - box.min, mid = 0.5 * (box.min + box.max);
  int a = 0;
  for (int k = 1; k < 3; ++k)
    if (size[k] > size[a]) a = k;
  const int u = (a + 1) % 3, w = (a + 2) % 3;
  std::vector<Vec3> path;
  for (int pass = 0; path.size() < 4 * count; ++pass) {
    const double angle = -0.6 + 0.3 * (pass % 5);
    Vec3 dir = Vec3::Zero();
    dir[u] = std::cos(angle);
    dir[w] = std::sin(angle);
    for (int i = 0; i <= 20; ++i) {
      Vec3 from = mid;
      from[a] += size[a] * (-0.3 + 0.6 * (pass % 2 ? 20 - i : i) / 20.0);
      if (ls.value(from) >= 0) continue;
      path.push_back(surface_along(ls, from, dir, size.norm()));
    }
    check(pass < 1000, "bench: the muscle's axis is not inside it; no stroke over it");
  }
  std::vector<implicit::Dab> dabs = implicit::lay_dabs(path, b.spacing * b.radius);
  check(dabs.size() >= count, "bench: the muscle is too small for a stroke of " + std::to_string(count) + " dabs");
  dabs.resize(count);
  return dabs;
}

// Per brush, on the scene's muscle `name` (its own level set, as sculpting starts from it): a dab
// as the modeler applies it (the dab, the snapshot published and the union query's block table
// patched with it), the same plus the touched part of the muscle re-meshed (the whole mesh
// assembled), and a stroke of 200 dabs from a fresh session. Medians over `repeats` strokes
// (per-dab figures: over all their dabs). 2 cm brush at strength 0.5, the default spacing.
nlohmann::ordered_json bench_sculpt(const model::Scene& s, const model::Rig& rig, int repeats, const std::string& name) {
  const int m = s.find_muscle(name);
  check(m >= 0, "bench: the scene has no muscle '" + name + "' to sculpt (--muscle)");
  const implicit::LevelSet& start = rig.muscle_sets[size_t(m)];
  implicit::UnionQuery muscles = rig.muscles_at(s.skeleton.forward(s.skeleton.rest_pose()));
  nlohmann::ordered_json out;
  out["muscle"] = name;
  out["voxel_size"] = start.voxel_size();
  out["radius"] = 0.02;
  out["dabs"] = 200;
  for (int k = 0; k <= int(implicit::Brush::subtract); ++k) {
    implicit::BrushSettings b;
    b.brush = implicit::Brush(k);
    b.radius = 0.02;
    b.strength = 0.5;
    const auto dabs = sculpt_path(start, b, 200);
    std::vector<double> dab_ms, mesh_ms, stroke_ms;
    Positions v;
    Triangles t;
    for (int r = 0; r < repeats; ++r) {
      for (const bool mesh : {false, true}) {
        implicit::SculptSession session(start);
        implicit::ChunkedMesh chunks;
        if (mesh) chunks = implicit::ChunkedMesh(start);
        const auto s0 = Clock::now();
        session.begin_stroke(b);
        for (const implicit::Dab& d : dabs) {
          const auto t0 = Clock::now();
          session.dab(d);
          const implicit::LevelSet now = session.publish();
          muscles.set_level_set(size_t(m), now);
          if (mesh) {
            chunks.update(now, session.take_change());
            chunks.assemble(v, t);
          }
          (mesh ? mesh_ms : dab_ms).push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        }
        session.end_stroke();
        if (!mesh) stroke_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - s0).count());
      }
    }
    out["brushes"][implicit::brush_name(b.brush)] = {
        {"ms_per_dab", median(dab_ms)}, {"ms_per_dab_and_mesh", median(mesh_ms)}, {"ms_per_stroke", median(stroke_ms)}};
  }
  muscles.set_level_set(size_t(m), start);
  return out;
}

}  // namespace

void print_size(const nlohmann::ordered_json& out) {
  if (out.contains("sculpt")) {
    const auto& k = out["sculpt"];
    std::printf("sculpt    %s at %.0f mm voxels, %.0f cm brush, %ld-dab strokes (dab = dab + snapshot + "
                "union query patch)\n",
                k["muscle"].get<std::string>().c_str(), 1e3 * k["voxel_size"].get<double>(),
                1e2 * k["radius"].get<double>(), k["dabs"].get<long>());
    for (const auto& [brush, b] : k["brushes"].items())
      std::printf("%s: %.2f ms per dab, %.2f ms per dab + remesh, %.0f ms per stroke\n", brush.c_str(),
                  b["ms_per_dab"].get<double>(), b["ms_per_dab_and_mesh"].get<double>(),
                  b["ms_per_stroke"].get<double>());
  }
  if (out.contains("implicit")) {
    const auto& i = out["implicit"];
    std::printf("implicit  %ld skin vertices x %ld muscles: value+gradient %.1f M queries/s on 1 "
                "thread, %.1f M/s on 2\n",
                i["points"].get<long>(), i["muscles"].get<long>(),
                i["queries_per_second_1_threads"].get<double>() / 1e6,
                i["queries_per_second_2_threads"].get<double>() / 1e6);
  }
  if (out.contains("sim")) {
    const auto& m = out["sim"];
    const std::string self = m["self_collision"].get<bool>()
                                 ? "self-collision at " + format_mm(m["self_thickness"].get<double>())
                                 : "no self-collision";
    std::printf("sim       %ld vertices, dt %.4g s, %d iterations, %s: %.2f ms/step (%.1f steps/s); "
                "forces %.2f, solve %.2f, constraints %.2f, self %.2f, strain %.2f ms; factor %.2f M entries (%.2f M "
                "stored), %.0f %% of them on one thread, in %s precision (probe %.1e)\n",
                m["vertices"].get<long>(), m["dt"].get<double>(), m["iterations"].get<int>(), self.c_str(),
                m["ms_per_step"].get<double>(), m["steps_per_second"].get<double>(),
                m["breakdown_ms"]["forces"].get<double>(), m["breakdown_ms"]["solve"].get<double>(),
                m["breakdown_ms"]["constraints"].get<double>(), m["breakdown_ms"]["self"].get<double>(), m["breakdown_ms"]["strain"].get<double>(),
                m["factor_entries"].get<double>() / 1e6,
                m["factor_entries_stored"].get<double>() / 1e6,
                100 * m["factor_serial_fraction"].get<double>(), m["factor_precision"].get<std::string>().c_str(),
                m["factor_half_difference"].get<double>());
  }
}

void run_bench(const BenchOptions& opt) {
  check(opt.what == "implicit" || opt.what == "sim" || opt.what == "sculpt" || opt.what == "all",
        "bench: unknown benchmark '" + opt.what + "' (expected implicit, sim, sculpt or all)");
  check(opt.dt > 0 && opt.dt <= 0.1, "bench: the time step must be within (0, 0.1] s");
  check(opt.iterations >= 0 && opt.iterations <= 1000, "bench: --iterations must be within [1, 1000]");
  model::Scene s = model::load_scene(opt.scene);
  if (opt.iterations > 0) s.simulation.iterations = opt.iterations;
  if (opt.self_collision) s.simulation.self_collision = *opt.self_collision;
  const auto t0 = Clock::now();
  const model::Rig rig = model::build_rig(s);
  const double rig_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  auto measure = [&](const model::Scene& scene, const model::Rig& r) {
    nlohmann::ordered_json o;
    // "all" is the skin's figures; sculpting (a minute of strokes) runs when asked for.
    if (opt.what == "sculpt") {
      o["sculpt"] = bench_sculpt(scene, r, opt.repeats, opt.muscle);
      return o;
    }
    if (opt.what != "sim") o["implicit"] = bench_implicit(scene, r, opt.repeats);
    if (opt.what != "implicit") o["sim"] = bench_sim(scene, r, opt.repeats, opt.dt);
    return o;
  };
  nlohmann::ordered_json out;
  out["scene"] = opt.scene;
  out["rig_ms"] = rig_ms;
  if (opt.vertices.empty()) {
    out.update(measure(s, rig));
  } else {
    out["sizes"] = nlohmann::ordered_json::array();
    for (const long n : opt.vertices) {
      check(n >= 500 && n <= model::kMaxRefinedVertices,
            "bench: --vertices must be within [500, " + std::to_string(model::kMaxRefinedVertices) + "]");
      model::RefineOptions ro;
      ro.edge_length = model::edge_length_for_vertices(rig.skin.mesh, n);
      const auto r0 = Clock::now();
      const model::Scene refined = model::refine_scene(s, rig, ro);
      const model::Rig rr = model::build_rig(refined);
      nlohmann::ordered_json o;
      o["requested_vertices"] = n;
      o["vertices"] = rr.skin.mesh.vertices.rows();
      o["edge_length"] = ro.edge_length;
      o["refine_and_rig_ms"] = std::chrono::duration<double, std::milli>(Clock::now() - r0).count();
      o.update(measure(refined, rr));
      out["sizes"].push_back(o);
    }
  }
  if (opt.json) {
    std::cout << out.dump(2) << "\n";
    return;
  }
  std::printf("scene %s (rig built in %.0f ms); medians of %d runs\n", opt.scene.c_str(), rig_ms,
              opt.repeats);
  if (opt.vertices.empty()) {
    print_size(out);
  } else {
    for (const auto& o : out["sizes"]) {
      std::printf("--- about %ld vertices (re-meshed to %ld at edge %.2f mm in %.1f s)\n",
                  o["requested_vertices"].get<long>(), o["vertices"].get<long>(),
                  1e3 * o["edge_length"].get<double>(), o["refine_and_rig_ms"].get<double>() / 1e3);
      print_size(o);
    }
  }
}

int cmd_bench(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"scene", "repeats", "vertices", "dt", "iterations", "muscle"},
                       {"help", "json", "self-collision", "no-self-collision"});
  if (a.has("help")) {
    std::cout << "leman bench [implicit|sim|sculpt|all] [--scene SCENE] [--repeats N] [--vertices N[,N...]]\n"
                 "            [--dt S] [--iterations K] [--self-collision | --no-self-collision]\n"
                 "            [--muscle NAME] [--json]\n"
                 "  implicit: value+gradient queries per second at the skin vertices, 1 and 2 threads\n"
                 "  sim: skin simulation steps per second (time step S, default 1/60 s) and the\n"
                 "  forces / solve / constraints / self(-collision) split, at K iterations per step\n"
                 "  (default: the scene's simulation.iterations). --self-collision turns the skin's\n"
                 "  self-collision on (at the scene's simulation.self_thickness; 0 picks 1 mm or\n"
                 "  0.3 of the mean edge), --no-self-collision off; default: the scene's setting\n"
                 "  (off in arm.json, on in arm_flex.json). --vertices re-meshes the skin to about\n"
                 "  each count first (e.g. 5000,20000,100000) and measures each.\n"
                 "  sculpt: per brush, a dab (with its snapshot and the union query's patch), a dab\n"
                 "  and the muscle's re-meshing, and a 200-dab stroke, on muscle NAME (default\n"
                 "  biceps) with a 2 cm brush; not part of all.\n"
                 "  The scene defaults to the sample arm.json (`leman info` names its folder); figures\n"
                 "  are medians of N runs.\n";
    return 0;
  }
  if (a.pos.size() > 1) throw Usage("bench takes at most one benchmark name");
  BenchOptions opt;
  if (!a.pos.empty()) opt.what = a.pos[0];
  opt.scene = a.has("scene") ? a.get("scene") : join_path(data_dir(), "characters/arm.json");
  if (a.has("repeats")) opt.repeats = parse_int(a.get("repeats"), "--repeats", 1, 1000);
  opt.json = a.has("json");
  if (a.has("dt")) opt.dt = parse_number(a.get("dt"), "--dt");
  if (a.has("muscle")) opt.muscle = a.get("muscle");
  if (a.has("self-collision") && a.has("no-self-collision"))
    throw Usage("bench: --self-collision and --no-self-collision exclude each other");
  if (a.has("self-collision")) opt.self_collision = true;
  if (a.has("no-self-collision")) opt.self_collision = false;
  if (a.has("iterations")) opt.iterations = parse_int(a.get("iterations"), "--iterations", 1, 1000);
  if (a.has("vertices")) {
    const std::string list = a.get("vertices");
    size_t start = 0;
    while (start <= list.size()) {
      const size_t comma = std::min(list.find(',', start), list.size());
      opt.vertices.push_back(parse_int(list.substr(start, comma - start), "--vertices", 500, 2000000));
      start = comma + 1;
    }
  }
  run_bench(opt);
  return 0;
}

}  // namespace leman::app
