// The skin simulation on its own thread: the window sets the posture it should reach and takes
// the latest positions each frame, so drawing never waits for a step.
#pragma once
#include <condition_variable>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "sim/skin_sim.h"

namespace leman::app {

class SimWorker {
 public:
  /// Starts stepping `rig`'s skin at time step `dt` (s) from the posture `joints` with muscle
  /// activations `acts`. Throws Error when the simulation cannot be set up.
  SimWorker(const model::Rig& rig, const model::SimSettings& settings, double dt, const std::vector<Iso3>& joints,
            const std::vector<double>& acts);
  ~SimWorker();  ///< stops and joins the thread
  SimWorker(const SimWorker&) = delete;
  SimWorker& operator=(const SimWorker&) = delete;

  /// The posture the next steps move toward.
  void set_target(const std::vector<Iso3>& joints, const std::vector<double>& acts);
  void set_running(bool on);
  /// Pulls skin vertex `vertex` toward `target` (world, m) with a drag spring; -1 lets go.
  void drag(long vertex, const Vec3& target);
  /// The skin slides over muscle `muscle`'s level set `level_set` from the next step on (a sculpt
  /// stroke's snapshot while it is drawn); its placement stays the rig's.
  void set_muscle_level_set(size_t muscle, implicit::LevelSet level_set);
  /// The latest positions, the last step's report and the steps taken so far.
  void snapshot(Positions& x, model::StepReport& report, long& steps);

 private:
  void loop();
  const model::Rig& rig_;
  model::SkinSim sim_;
  implicit::UnionQuery muscles_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<Iso3> joints_;
  std::vector<double> acts_;
  Positions positions_;
  model::StepReport report_;
  long steps_ = 0;
  long drag_vertex_ = -1;
  Vec3 drag_target_ = Vec3::Zero();
  std::vector<std::pair<size_t, implicit::LevelSet>> pending_level_sets_;
  bool running_ = true, stop_ = false;
  std::thread thread_;
};

}  // namespace leman::app
