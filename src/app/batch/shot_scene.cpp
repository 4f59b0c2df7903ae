#include "app/batch/shot_scene.h"

#include <cmath>
#include <set>

#include "core/error.h"
#include "document/bake.h"
#include "document/scene_io.h"

namespace leman::app {
namespace {

std::string seconds(double t) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g s", t);
  return buf;
}

// Runs f; an Error it throws gets "<key>: " in front, so the message names the manifest's key.
template <class F>
auto keyed(const char* key, F f) {
  try {
    return f();
  } catch (const Error& e) {
    throw Error(std::string(key) + ": " + e.what());
  }
}

const model::Scene& scene_file(const std::string& path, ShotFiles& files) {
  auto it = files.scenes.find(path);
  if (it == files.scenes.end()) it = files.scenes.emplace(path, model::load_scene(path)).first;
  return it->second;
}

const model::Bvh& bvh_file(const std::string& path, ShotFiles& files) {
  auto it = files.bvhs.find(path);
  if (it == files.bvhs.end()) it = files.bvhs.emplace(path, model::read_bvh(path)).first;
  return it->second;
}

}  // namespace

model::Bvh bvh_frames(const model::Bvh& bvh, int first, int count) {
  check(first >= 0 && first < bvh.frames && count >= 1,
        "bvh_frames: the range is outside the motion");
  count = std::min(count, bvh.frames - first);
  model::Bvh out = bvh;
  out.motion = bvh.motion.middleRows(first, count);
  out.frames = count;
  return out;
}

model::Animation animation_from(const model::Scene& scene, double t0) {
  const auto& keys = scene.animation.keys;
  if (keys.empty() || t0 <= 0) return scene.animation;
  const model::Skeleton& sk = scene.skeleton;
  const model::Pose pose = model::evaluate(sk, scene.animation, t0, &scene.pose);
  // Key at 0 only the channels the animation keys, so the others keep their fallback.
  std::set<std::string> joints, activations;
  bool root = false;
  for (const auto& k : keys) {
    for (const auto& [name, values] : k.joints) joints.insert(name);
    for (const auto& [name, value] : k.activations) activations.insert(name);
    root = root || k.root.has_value();
  }
  model::KeyPosture start;
  start.time = 0;
  for (const auto& name : joints) {
    const int j = sk.find(name);
    if (j < 0) continue;
    const int off = sk.dof_offset(j);
    std::vector<double> v;
    for (size_t d = 0; d < sk.joints[size_t(j)].dofs.size(); ++d)
      v.push_back(pose.dofs[off + long(d)]);
    start.joints[name] = v;
  }
  if (root) start.root = pose.root;
  const std::vector<double> acts = scene.activations_at(t0);
  for (const auto& name : activations) {
    const int m = scene.find_muscle(name);
    if (m >= 0) start.activations[name] = acts[size_t(m)];
  }
  model::Animation out;
  out.keys.push_back(start);
  for (const auto& k : keys)
    if (k.time > t0 + 1e-9) {
      model::KeyPosture later = k;
      later.time -= t0;
      out.keys.push_back(later);
    }
  return out;
}

double shot_fps(const Shot& shot, const model::Scene& scene) {
  return shot.fps > 0 ? shot.fps : scene.simulation.fps;
}

int shot_frame_count(const Shot& shot, const model::Scene& scene) {
  return shot.frames > 0 ? shot.frames : model::default_frame_count(scene, shot_fps(shot, scene));
}

model::Scene shot_scene(const Shot& shot, ShotFiles& files) {
  model::Scene s = keyed("scene", [&] { return scene_file(shot.scene, files); });
  const double fps = shot_fps(shot, s);
  const double t0 = shot.first / fps;
  if (shot.motion) {
    const model::Bvh& bvh = keyed(
        "motion.bvh", [&]() -> const model::Bvh& { return bvh_file(shot.motion->bvh, files); });
    const model::RetargetMap map = keyed("motion.map", [&] {
      return model::parse_retarget_map(shot.motion->map.dump(), shot.motion->bvh + " map");
    });
    // The BVH frames the shot covers: from its first frame to past its last by one key spacing,
    // so the retargeted curve reaches the end of the shot.
    const int b0 = int(std::lround(t0 / bvh.frame_time));
    if (b0 >= bvh.frames)
      throw Error("frames: the shot starts at frame " + std::to_string(shot.first) + " (" +
                  seconds(t0) + " at " + std::to_string(fps) + " fps) but " + shot.motion->bvh +
                  " lasts " + seconds((bvh.frames - 1) * bvh.frame_time));
    int count = bvh.frames - b0;
    if (shot.frames > 0)
      count =
          std::min(count, int(std::ceil((shot.frames - 1) / fps / bvh.frame_time)) + map.every + 1);
    s = keyed("motion.map",
              [&] { return model::retarget_bvh(bvh_frames(bvh, b0, count), s, map); });
  } else if (shot.first > 0) {
    if (t0 > s.animation.duration() + 1e-9)
      throw Error("frames: the shot starts at frame " + std::to_string(shot.first) + " (" +
                  seconds(t0) + ") after the end of the scene's animation (" +
                  seconds(s.animation.duration()) + ")");
    s.animation = animation_from(s, t0);
  }
  s.simulation.fps = fps;
  if (shot.substeps > 0) s.simulation.substeps = shot.substeps;
  return s;
}

std::vector<ShotTiming> check_shots(const Manifest& manifest) {
  ShotFiles files;
  std::vector<ShotTiming> counts;
  std::string errors;
  for (const auto& shot : manifest.shots) {
    try {
      const model::Scene s = shot_scene(shot, files);
      counts.push_back({shot_fps(shot, s), shot_frame_count(shot, s)});
    } catch (const Error& e) {
      errors +=
          (errors.empty() ? "" : "\n") + manifest.path + ": shot '" + shot.name + "': " + e.what();
      counts.push_back({});
    }
  }
  if (!errors.empty()) throw Error(errors);
  return counts;
}

}  // namespace leman::app
