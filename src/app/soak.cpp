#include "app/soak.h"
#include "app/args.h"
#include "app/subcommands.h"
#include "document/scene_io.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <random>

#include "core/error.h"
#include "document/bake.h"
#include "document/rig_build.h"

namespace leman::app {
namespace {

// Resident set size (MiB) from /proc/self/statm.
double resident_mib() {
  FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return -1;
  long pages = 0, resident = 0;
  const int n = std::fscanf(f, "%ld %ld", &pages, &resident);
  std::fclose(f);
  return n == 2 ? double(resident) * double(::sysconf(_SC_PAGESIZE)) / (1024.0 * 1024.0) : -1;
}

}  // namespace

model::Animation random_keys(const model::Skeleton& skeleton, double duration, double key_every,
                             uint64_t seed) {
  check(key_every > 0 && duration >= 0, "soak: key spacing must be positive");
  std::mt19937_64 rng(seed);
  // Uniform doubles from the raw generator (std::uniform_real_distribution's output is not
  // specified across standard libraries; this is).
  auto unit = [&] { return double(rng() >> 11) * 0x1.0p-53; };
  model::Animation a;
  const long count = long(std::ceil(duration / key_every)) + 1;
  for (long k = 0; k < count; ++k) {
    model::KeyPosture key;
    key.time = double(k) * key_every;
    for (const auto& j : skeleton.joints) {
      if (j.dofs.empty()) continue;
      std::vector<double> v;
      for (const auto& d : j.dofs) v.push_back(d.min_deg + unit() * (d.max_deg - d.min_deg));
      key.joints[j.name] = v;
    }
    key.ease_in = unit();
    key.ease_out = unit();
    a.keys.push_back(key);
  }
  return a;
}

nlohmann::ordered_json run_soak(const model::Scene& scene, const SoakOptions& opt) {
  check(opt.frames >= 1 && opt.frames <= 1000000, "soak: frames must be within [1, 1000000]");
  model::Scene s = scene;
  const double fps = s.simulation.fps;
  s.animation = random_keys(s.skeleton, double(opt.frames) / fps, opt.key_every, opt.seed);
  const auto t0 = std::chrono::steady_clock::now();
  const model::Rig rig = model::build_rig(s);
  const double bar = 0.5 * s.implicit.voxel_size;

  std::vector<std::pair<int, double>> memory;  // (frame, MiB)
  memory.push_back({-1, resident_mib()});
  model::BakeOptions bo;
  bo.frames = opt.frames;
  bo.write_obj = false;
  bo.progress = opt.progress;
  const int every = std::max(1, opt.frames / 50);
  bo.on_frame = [&](int frame, double, const Positions&) {
    if ((frame + 1) % every == 0 || frame + 1 == opt.frames) memory.push_back({frame, resident_mib()});
  };
  const model::BakeResult res = model::bake(s, rig, bo);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  int over = 0, nonfinite = 0;
  double worst = 0, worst_pinned = 0;
  int worst_frame = 0;
  std::vector<double> ms;
  for (size_t i = 0; i < res.frames.size(); ++i) {
    const auto& f = res.frames[i];
    if (f.max_penetration > bar) ++over;
    if (!f.finite) ++nonfinite;
    worst_pinned = std::max(worst_pinned, f.max_pinned_penetration);
    if (f.max_penetration > worst) worst = f.max_penetration, worst_frame = int(i);
    ms.push_back(f.ms);
  }
  std::sort(ms.begin(), ms.end());
  // Memory once the first tenth of the run is done (the warm-up's allocations are made) against
  // the end of the run.
  double settled = memory.back().second, peak = 0;
  for (auto it = memory.rbegin(); it != memory.rend(); ++it)
    if (it->first + 1 >= opt.frames / 10) settled = it->second;
  for (const auto& m : memory) peak = std::max(peak, m.second);
  nlohmann::ordered_json out;
  out["scene"] = s.name;
  out["frames"] = res.frames.size();
  out["seed"] = opt.seed;
  out["keys"] = s.animation.keys.size();
  out["vertices"] = res.vertices;
  out["penetration_bar"] = bar;
  out["max_penetration"] = worst;
  out["worst_frame"] = worst_frame;
  out["frames_over_bar"] = over;
  out["max_pinned_penetration"] = worst_pinned;
  out["nonfinite_frames"] = nonfinite;
  out["median_frame_ms"] = ms.empty() ? 0.0 : ms[ms.size() / 2];
  out["wall_seconds"] = wall;
  out["rss_mib_after_rig"] = memory.front().second;
  out["rss_mib_settled"] = settled;
  out["rss_mib_end"] = memory.back().second;
  out["rss_mib_peak"] = peak;
  out["rss_growth_mib"] = memory.back().second - settled;
  nlohmann::ordered_json samples = nlohmann::ordered_json::array();
  for (const auto& [frame, mib] : memory) samples.push_back({frame + 1, mib});
  out["rss_samples"] = samples;
  return out;
}

int cmd_soak(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"frames", "seed", "key-every"}, {"help", "json"});
  if (a.has("help")) {
    std::cout << "leman soak SCENE [--frames N] [--seed S] [--key-every SECONDS] [--json]\n"
                 "  Replaces the animation by random key postures (every DOF uniform within its\n"
                 "  limits, random ease) every SECONDS (default 0.5), bakes N frames (default 3000)\n"
                 "  without writing them, and reports the penetration against the half-voxel bar,\n"
                 "  frame times and the resident memory sampled through the run. S seeds the\n"
                 "  postures (default 1).\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("soak takes exactly one SCENE");
  SoakOptions opt;
  if (a.has("frames")) opt.frames = parse_int(a.get("frames"), "--frames", 1, 1000000);
  if (a.has("seed")) opt.seed = uint64_t(parse_int(a.get("seed"), "--seed", 0, 2147483647));
  if (a.has("key-every")) {
    opt.key_every = parse_number(a.get("key-every"), "--key-every");
    if (!(opt.key_every >= 0.05 && opt.key_every <= 60)) throw Usage("--key-every must be within [0.05, 60] seconds");
  }
  opt.progress = stderr_progress;
  const auto r = run_soak(model::load_scene(a.pos[0]), opt);
  if (a.has("json")) {
    std::cout << r.dump(2) << "\n";
  } else {
    std::printf("soak  %d frames of %d random key postures, %ld skin vertices\n", r["frames"].get<int>(),
                r["keys"].get<int>(), r["vertices"].get<long>());
    std::printf("  penetration  max %.2f mm (frame %d), %d frames over the %.2f mm bar, %d non-finite\n",
                1e3 * r["max_penetration"].get<double>(), r["worst_frame"].get<int>(),
                r["frames_over_bar"].get<int>(), 1e3 * r["penetration_bar"].get<double>(),
                r["nonfinite_frames"].get<int>());
    std::printf("               pinned skin %.2f mm inside at most (pins hold it to its link)\n",
                1e3 * r["max_pinned_penetration"].get<double>());
    std::printf("  memory       %.1f MiB after the rig, %.1f MiB settled, %.1f MiB at the end (%+.1f MiB)\n",
                r["rss_mib_after_rig"].get<double>(), r["rss_mib_settled"].get<double>(),
                r["rss_mib_end"].get<double>(), r["rss_growth_mib"].get<double>());
    std::printf("  time         %.1f ms per frame (median), %.1f s in all\n", r["median_frame_ms"].get<double>(),
                r["wall_seconds"].get<double>());
  }
  return 0;
}

}  // namespace leman::app
