// What the window builds from the document: the rig (muscle level sets, the skin), the muscles'
// meshes, the picker, and the skin simulating on its worker thread. Rebuilt after a change of
// what it depends on; each frame it follows the posture and takes the simulation's snapshot.
#pragma once
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "app/viewer/sim_worker.h"
#include "document/scene.h"
#include "mesh/picker.h"
#include "ui/renderer.h"

namespace leman::app {

class Stage {
 public:
  using Log = std::function<void(const std::string&)>;
  explicit Stage(Log log) : log_(std::move(log)) {}

  /// After a document change: a rebuild when what the rig depends on changed (or there is no
  /// rig yet), else a new simulation when only its settings changed. `joints` and `acts` are
  /// the posture shown now.
  void sync(const model::Scene& scene, const std::vector<Iso3>& joints, const std::vector<double>& acts,
            bool simulate);
  /// Rebuilds the rig, reusing what did not change since the last build, and restarts the
  /// simulation. A scene that gives no rig keeps the error (rig_error()) and shows its muscles.
  void rebuild(const model::Scene& scene, const std::vector<Iso3>& joints, const std::vector<double>& acts,
               bool simulate);
  /// A new simulation of the current rig from the posture `joints`.
  void restart_sim(const model::Scene& scene, const std::vector<Iso3>& joints, const std::vector<double>& acts,
                   bool simulate);
  /// Drops the rig (the next rebuild reuses nothing) and the simulation.
  void forget();
  void stop_sim() { worker_.reset(); }

  /// Per frame: the simulation moves toward `joints`; the latest skin is taken (the picker
  /// follows it).
  void follow(const std::vector<Iso3>& joints, const std::vector<double>& acts, bool simulate);
  /// The muscles placed by `xf` for this frame: drawn and picked there.
  void place_muscles(const std::vector<Aff3>& xf);
  /// Shows muscle `m` with this mesh (its own frame) until the next rebuild: a sculpt stroke's
  /// surface as it grows. It is picked as the rebuild left it.
  void show_muscle_mesh(size_t m, const Positions& vertices, const Triangles& triangles);

  const model::Rig* rig() const { return rig_.get(); }
  const std::string& rig_error() const { return rig_error_; }
  SimWorker* worker() const { return worker_.get(); }
  mesh::Picker& picker() const { return *picker_; }
  int skin_pick() const { return skin_pick_; }
  /// The picker's mesh id of each muscle (-1 for a muscle without a surface).
  const std::vector<int>& muscle_pick() const { return muscle_pick_; }
  /// Muscle meshes in their own frames, and placed for this frame.
  const std::vector<ui::DrawMesh>& muscle_local() const { return muscle_local_; }
  const std::vector<Positions>& muscle_world() const { return muscle_world_; }
  /// The skin as the simulation has it now (the rest skin before the first step).
  const Positions& skin() const { return skin_; }
  const model::StepReport& report() const { return report_; }
  long steps() const { return steps_; }

 private:
  bool needs_rebuild(const model::Scene& s) const;
  Log log_;
  std::unique_ptr<model::Rig> rig_;
  std::string rig_error_;
  model::Scene rig_scene_;  // the scene the rig was built from
  model::SimSettings sim_settings_;
  std::unique_ptr<SimWorker> worker_;
  std::unique_ptr<mesh::Picker> picker_ = std::make_unique<mesh::Picker>();
  int skin_pick_ = -1;
  std::vector<int> muscle_pick_;
  std::vector<ui::DrawMesh> muscle_local_;
  std::vector<Positions> muscle_world_;
  Positions skin_;
  model::StepReport report_;
  long steps_ = 0;
};

}  // namespace leman::app
