#include "app/viewer/sim_worker.h"

namespace leman::app {

SimWorker::SimWorker(const model::Rig& rig, const model::SimSettings& settings, double dt,
                     const std::vector<Iso3>& joints, const std::vector<double>& acts)
    : rig_(rig), sim_(rig, settings, dt), muscles_(rig.muscles_at(joints, &acts)) {
  sim_.reset(joints, muscles_);
  joints_ = joints;
  acts_ = acts;
  positions_ = sim_.positions();
  thread_ = std::thread([this] { loop(); });
}

SimWorker::~SimWorker() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

void SimWorker::set_target(const std::vector<Iso3>& joints, const std::vector<double>& acts) {
  std::lock_guard<std::mutex> lock(mutex_);
  joints_ = joints;
  acts_ = acts;
}

void SimWorker::set_running(bool on) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    running_ = on;
  }
  wake_.notify_all();
}

void SimWorker::drag(long vertex, const Vec3& target) {
  std::lock_guard<std::mutex> lock(mutex_);
  drag_vertex_ = vertex;
  drag_target_ = target;
}

void SimWorker::set_muscle_level_set(size_t muscle, implicit::LevelSet level_set) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& [i, ls] : pending_level_sets_)
    if (i == muscle) {
      ls = std::move(level_set);  // only the newest snapshot matters
      return;
    }
  pending_level_sets_.emplace_back(muscle, std::move(level_set));
}

void SimWorker::snapshot(Positions& x, model::StepReport& report, long& steps) {
  std::lock_guard<std::mutex> lock(mutex_);
  x = positions_;
  report = report_;
  steps = steps_;
}

void SimWorker::loop() {
  long applied_drag = -1;
  while (true) {
    std::vector<Iso3> joints;
    std::vector<double> acts;
    long dv;
    Vec3 dt;
    std::vector<std::pair<size_t, implicit::LevelSet>> level_sets;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || running_; });
      if (stop_) return;
      joints = joints_;
      acts = acts_;
      dv = drag_vertex_;
      dt = drag_target_;
      level_sets.swap(pending_level_sets_);
    }
    for (auto& [i, ls] : level_sets)
      if (i < muscles_.size() && ls.valid()) muscles_.set_level_set(i, std::move(ls));
    if (dv != applied_drag) {
      if (dv < 0) sim_.clear_drag();
      applied_drag = dv;
    }
    if (dv >= 0) sim_.set_drag(dv, dt, 50.0);
    muscles_.set_transforms(rig_.muscle_transforms(joints, &acts));
    const model::StepReport r = sim_.step(joints, muscles_);
    std::lock_guard<std::mutex> lock(mutex_);
    positions_ = sim_.positions();
    report_ = r;
    ++steps_;
  }
}

}  // namespace leman::app
