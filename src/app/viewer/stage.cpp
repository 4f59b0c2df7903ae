#include "app/viewer/stage.h"

#include "core/error.h"
#include "document/rig_build.h"

namespace leman::app {

void Stage::sync(const model::Scene& s, const std::vector<Iso3>& joints, const std::vector<double>& acts,
                 bool simulate) {
  if (!rig_ || needs_rebuild(s))
    rebuild(s, joints, acts, simulate);
  else if (!(s.simulation == sim_settings_))
    restart_sim(s, joints, acts, simulate);
}

bool Stage::needs_rebuild(const model::Scene& s) const {
  const model::Scene& r = rig_scene_;
  return !(s.skeleton == r.skeleton) || !(s.muscles == r.muscles) || !(s.implicit == r.implicit) ||
         !(s.skin == r.skin) || !(s.fat == r.fat) || !(s.tissue == r.tissue) || !(s.pins == r.pins) ||
         !(s.fat_paint == r.fat_paint) || !(s.tissue_paint == r.tissue_paint) || s.skin_layers != r.skin_layers;
}

void Stage::rebuild(const model::Scene& scene, const std::vector<Iso3>& joints, const std::vector<double>& acts,
                    bool simulate) {
  worker_.reset();
  // What did not change is reused from the previous rig (level sets, the generated skin).
  std::unique_ptr<model::Rig> old_rig = std::move(rig_);
  const model::Scene old_scene = rig_scene_;
  const bool had_rig = old_rig && rig_error_.empty();
  rig_scene_ = scene;
  picker_ = std::make_unique<mesh::Picker>();
  skin_pick_ = -1;
  std::vector<ui::DrawMesh> old_meshes = std::move(muscle_local_);
  muscle_pick_.clear();
  muscle_local_.clear();
  try {
    model::RigCache cache;
    if (had_rig) cache = {&old_scene, old_rig.get()};
    rig_ = std::make_unique<model::Rig>(model::build_rig(rig_scene_, {}, cache));
    rig_error_.clear();
  } catch (const Error& e) {
    rig_error_ = e.what();
    // A skeleton without a skin is still a document: show the muscles' shapes if they build.
    try {
      auto partial = std::make_unique<model::Rig>();
      model::place_muscles(rig_scene_, *partial);
      for (size_t i = 0; i < rig_scene_.muscles.size(); ++i)
        partial->muscle_sets.push_back(model::muscle_level_set(rig_scene_, i));
      rig_ = std::move(partial);
    } catch (const Error&) {
    }
  }
  if (!rig_) return;
  for (size_t m = 0; m < rig_->muscle_sets.size(); ++m) {
    // Re-polygonise only the muscles whose level set changed.
    ui::DrawMesh dm;
    const int k = old_rig ? old_scene.find_muscle(rig_scene_.muscles[m].name) : -1;
    if (k >= 0 && size_t(k) < old_meshes.size() && size_t(k) < old_rig->muscle_sets.size() &&
        rig_->muscle_sets[m].shares(old_rig->muscle_sets[size_t(k)]))
      dm = old_meshes[size_t(k)];
    else
      rig_->muscle_sets[m].polygonise(dm.vertices, dm.triangles);
    muscle_local_.push_back(dm);
    // Picked in its own frame, placed by the muscle's transform each frame (no refit).
    int id = -1;
    try {
      if (dm.triangles.rows() > 0) id = picker_->add_placed_mesh(dm.vertices, dm.triangles);
    } catch (const Error& e) {
      log_(std::string("error: ") + e.what());  // shown, not pickable
    }
    muscle_pick_.push_back(id);
  }
  if (rig_->skin.mesh.vertices.rows() > 0) {
    try {
      skin_pick_ = picker_->add_mesh(rig_->skin.mesh.vertices, rig_->skin.mesh.triangles, true);
    } catch (const Error& e) {
      log_(std::string("error: ") + e.what());
    }
    skin_ = rig_->skin.mesh.vertices;
    restart_sim(scene, joints, acts, simulate);
  }
}

void Stage::restart_sim(const model::Scene& s, const std::vector<Iso3>& joints, const std::vector<double>& acts,
                        bool simulate) {
  worker_.reset();
  if (!rig_ || rig_->skin.mesh.vertices.rows() == 0) return;
  sim_settings_ = s.simulation;
  try {
    worker_ = std::make_unique<SimWorker>(*rig_, s.simulation, 1.0 / (s.simulation.fps * s.simulation.substeps), joints,
                                          acts);
    worker_->set_running(simulate);
  } catch (const Error& e) {
    log_(std::string("error: ") + e.what());
  }
}

void Stage::forget() {
  worker_.reset();
  rig_.reset();
}

void Stage::follow(const std::vector<Iso3>& joints, const std::vector<double>& acts, bool simulate) {
  if (!worker_) return;
  worker_->set_target(joints, acts);
  worker_->set_running(simulate);
  worker_->snapshot(skin_, report_, steps_);
  if (skin_pick_ >= 0) picker_->update(skin_pick_, skin_);
}

void Stage::show_muscle_mesh(size_t m, const Positions& vertices, const Triangles& triangles) {
  check(m < muscle_local_.size(), "stage: no muscle " + std::to_string(m));
  muscle_local_[m].vertices = vertices;
  muscle_local_[m].triangles = triangles;
}

void Stage::place_muscles(const std::vector<Aff3>& xf) {
  muscle_world_.clear();
  for (size_t m = 0; m < muscle_local_.size() && m < xf.size(); ++m) {
    Positions v = muscle_local_[m].vertices;
    for (long i = 0; i < v.rows(); ++i) v.row(i) = (xf[m] * Vec3(v.row(i))).transpose();
    // A placement the picker cannot take (not finite) leaves the muscle where it was picked last.
    if (muscle_pick_[m] >= 0 && xf[m].matrix().allFinite() && xf[m].matrix().cwiseAbs().maxCoeff() <= 1e30)
      picker_->set_transform(muscle_pick_[m], xf[m]);
    muscle_world_.push_back(std::move(v));
  }
}

}  // namespace leman::app
