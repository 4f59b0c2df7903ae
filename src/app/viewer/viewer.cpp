#include "app/viewer/viewer.h"

#include <imgui.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "app/viewer/events.h"
#include "app/viewer/listen.h"
#include "core/error.h"
#include "core/files.h"
#include "mesh/picker.h"
#include "implicit/superquadric.h"
#include "rig/animation.h"
#include "document/bake.h"
#include "document/commands.h"
#include "formats/gltf.h"
#include "rig/ik.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "sim/skin_sim.h"
#include "ui/camera.h"
#include "ui/gizmo.h"
#include "ui/png.h"
#include "ui/renderer.h"
#include "ui/window.h"

namespace leman::app {
namespace {

using json = nlohmann::json;
using ui::InputEvent;

// ---------------------------------------------------------------------------------------------
// The skin simulation runs on its own thread: the window keeps drawing the latest positions.

class SimWorker {
 public:
  SimWorker(const model::Rig& rig, const model::SimSettings& settings, double dt,
            const std::vector<Iso3>& joints, const std::vector<double>& acts)
      : rig_(rig), sim_(rig, settings, dt), muscles_(rig.muscles_at(joints, &acts)) {
    sim_.reset(joints, muscles_);
    joints_ = joints;
    acts_ = acts;
    positions_ = sim_.positions();
    thread_ = std::thread([this] { loop(); });
  }
  ~SimWorker() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }
  void set_target(const std::vector<Iso3>& joints, const std::vector<double>& acts) {
    std::lock_guard<std::mutex> lock(mutex_);
    joints_ = joints;
    acts_ = acts;
  }
  void set_running(bool on) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      running_ = on;
    }
    wake_.notify_all();
  }
  void drag(long vertex, const Vec3& target) {
    std::lock_guard<std::mutex> lock(mutex_);
    drag_vertex_ = vertex;
    drag_target_ = target;
  }
  void snapshot(Positions& x, model::StepReport& report, long& steps) {
    std::lock_guard<std::mutex> lock(mutex_);
    x = positions_;
    report = report_;
    steps = steps_;
  }

 private:
  void loop() {
    long applied_drag = -1;
    while (true) {
      std::vector<Iso3> joints;
      std::vector<double> acts;
      long dv;
      Vec3 dt;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [&] { return stop_ || running_; });
        if (stop_) return;
        joints = joints_;
        acts = acts_;
        dv = drag_vertex_;
        dt = drag_target_;
      }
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
  bool running_ = true, stop_ = false;
  std::thread thread_;
};

Eigen::Vector4f muscle_colour(size_t i) {
  static const float palette[][3] = {{0.74f, 0.27f, 0.24f}, {0.80f, 0.47f, 0.25f}, {0.62f, 0.25f, 0.36f},
                                     {0.78f, 0.36f, 0.30f}, {0.70f, 0.55f, 0.30f}, {0.55f, 0.22f, 0.22f},
                                     {0.84f, 0.40f, 0.42f}, {0.66f, 0.40f, 0.22f}};
  const auto& c = palette[i % (sizeof palette / sizeof palette[0])];
  return {c[0], c[1], c[2], 1.0f};
}

bool file_exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

double mtime(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 ? double(st.st_mtime) : 0.0;
}

model::Scene empty_scene() {
  return model::parse_scene(R"({"leman_scene": 1, "name": "untitled", "skeleton": {"joints": [{"name": "root", "parent": null}]}})",
                            "new scene", ".");
}

// ---------------------------------------------------------------------------------------------

enum class Selection { none, joint, muscle, skin };

class Viewer {
 public:
  Viewer(const ViewOptions& opt)
      : opt_(opt),
        window_(opt.width, opt.height, "LEMAN", true),
        doc_(opt.scene.empty() ? empty_scene() : model::load_scene(opt.scene)),
        path_(opt.scene) {
    if (!opt.script.empty()) script_ = parse_events(read_file(opt.script), opt.script);
    if (!opt.record.empty()) {
      record_.open(opt.record, std::ios::trunc);
      if (!record_) throw Error(opt.record + ": cannot write the event recording");
    }
    recovery_ = path_.empty() ? untitled_recovery() : path_ + ".recovery.json";
    if (file_exists(recovery_) && mtime(recovery_) >= mtime(path_)) offer_recovery_ = true;
    renderer_ = std::make_unique<ui::Renderer>();
    if (!opt.listen.empty()) {
      listener_ = std::make_unique<Listener>(opt.listen);
      log("listening on " + opt.listen);
    }
    if (!path_.empty()) remember(path_);
    rebuild();
    frame_all();
    log("opened " + (path_.empty() ? std::string("a new scene") : path_));
  }

  int run() {
    double last_autosave = window_.time();
    const double started = window_.time();
    while (!window_.should_close()) {
      window_.poll();
      finish_long();
      if (!busy()) feed_script();
      serve_listener();
      process_events();
      update();
      draw();
      window_.render_ui();
      if (version_ != autosaved_version_ && window_.time() - last_autosave > opt_.autosave_seconds) {
        autosave();
        last_autosave = window_.time();
      }
      const bool last = script_done() && opt_.exit_after_script;
      if (last && !opt_.screenshot.empty()) screenshot(opt_.screenshot);
      if (!pending_screenshot_.empty()) {
        screenshot(pending_screenshot_);
        pending_screenshot_.clear();
      }
      window_.swap();
      ++frame_;
      if (last) break;
    }
    if (!opt_.screenshot.empty() && !opt_.exit_after_script) {
      draw();
      window_.render_ui();
      screenshot(opt_.screenshot);
      window_.swap();
    }
    const double seconds = window_.time() - started;
    std::fprintf(stderr, "leman view: %ld frames in %.2f s (%.1f frames/s), %ld simulation steps (%.1f steps/s)\n",
                 frame_, seconds, double(frame_) / std::max(seconds, 1e-9), steps_,
                 double(steps_) / std::max(seconds, 1e-9));
    if (long_thread_.joinable()) {
      long_cancel_ = true;
      long_thread_.join();
    }
    worker_.reset();
    if (version_ == saved_version_) std::remove(recovery_.c_str());
    return errors_in_script_ ? 1 : 0;
  }

 private:
  // --- long commands (refine) run on a copy of the document in a thread ---------------------
  // Runs `job` on a thread with a progress bar and Cancel. With `changes_doc` the job edits
  // long_doc_ (a copy of the document) and the copy replaces the document when it succeeds.
  void start_job(const std::string& what, bool changes_doc, std::function<void(const ProgressFn&)> job) {
    if (long_thread_.joinable()) return;
    long_changes_doc_ = changes_doc;
    long_cancel_ = false;
    long_done_ = false;
    long_progress_ = 0;
    long_what_ = what;
    long_doc_ = std::make_unique<model::Document>(doc_);
    long_thread_ = std::thread([this, job = std::move(job)] {
      const ProgressFn progress = [this](double f, const std::string&) {
        long_progress_ = f;
        return !long_cancel_.load();
      };
      try {
        job(progress);
      } catch (const Error& e) {
        std::lock_guard<std::mutex> lock(long_mutex_);
        long_error_ = e.what();
      } catch (const Cancelled&) {
        std::lock_guard<std::mutex> lock(long_mutex_);
        long_error_ = "cancelled";
      }
      long_done_ = true;
    });
  }

  void start_long(const std::string& cmd, const std::string& what) {
    start_job(what, true, [this, cmd](const ProgressFn& progress) {
      long_doc_->progress = progress;
      long_doc_->apply(cmd, "view");
    });
  }

  void finish_long() {
    if (!long_thread_.joinable() || !long_done_) return;
    long_thread_.join();
    std::string error;
    {
      std::lock_guard<std::mutex> lock(long_mutex_);
      error.swap(long_error_);
    }
    if (error.empty() && long_changes_doc_) {
      long_doc_->progress = {};
      doc_ = std::move(*long_doc_);
      ++version_;
      after_change();
      log(long_what_ + ": done");
    } else if (error.empty()) {
      log(long_what_ + ": done");
    } else {
      log(long_what_ + ": " + error);
    }
    long_doc_.reset();
  }

  bool busy() const { return long_thread_.joinable(); }

  // --- document ---------------------------------------------------------------------------
  // Applies a command; "" on success, else the error (also logged).
  std::string try_command(const std::string& json_text, const std::string& origin) {
    std::string error;
    if (busy()) {
      error = origin + ": wait for " + long_what_ + " to finish (or cancel it)";
    } else {
      try {
        doc_.apply(json_text, origin);
        ++version_;
        after_change();
        return "";
      } catch (const Error& e) {
        error = e.what();
      } catch (const Cancelled&) {
        error = origin + ": cancelled";
      }
    }
    log("error: " + error);
    return error;
  }
  bool command(const std::string& json_text, const std::string& origin) {
    const bool ok = try_command(json_text, origin).empty();
    if (!ok && !script_.empty()) errors_in_script_ = true;
    return ok;
  }
  bool command(const json& j) { return command(j.dump(), "view"); }

  void undo() { history(false); }
  void redo() { history(true); }
  void history(bool forward) {
    if (busy() || !(forward ? doc_.redo() : doc_.undo())) return;
    ++version_;
    after_change();
    log(forward ? "redo" : "undo");
  }

  void after_change() {
    const model::Scene& s = doc_.scene();
    if (!rig_ || needs_rebuild(s)) {
      rebuild();
    } else if (!(s.simulation == sim_settings_)) {
      restart_sim();
    }
    if (selected_joint_ >= int(s.skeleton.joints.size())) selected_joint_ = -1;
    if (selected_muscle_ >= int(s.muscles.size())) selected_muscle_ = -1;
  }

  bool needs_rebuild(const model::Scene& s) const {
    const model::Scene& r = rig_scene_;
    return !(s.skeleton == r.skeleton) || !(s.muscles == r.muscles) || !(s.implicit == r.implicit) ||
           !(s.skin == r.skin) || !(s.fat == r.fat) || !(s.tissue == r.tissue) || !(s.pins == r.pins) ||
           !(s.fat_paint == r.fat_paint) || !(s.tissue_paint == r.tissue_paint) ||
           s.skin_layers != r.skin_layers;
  }

  void rebuild() {
    worker_.reset();
    // What did not change is reused from the previous rig (level sets, the generated skin).
    std::unique_ptr<model::Rig> old_rig = std::move(rig_);
    const model::Scene old_scene = rig_scene_;
    const bool had_rig = old_rig && rig_error_.empty();
    rig_scene_ = doc_.scene();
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
    if (rig_) {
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
        muscle_pick_.push_back(dm.triangles.rows() > 0 ? picker_->add_placed_mesh(dm.vertices, dm.triangles) : -1);
      }
      if (rig_->skin.mesh.vertices.rows() > 0) {
        skin_pick_ = picker_->add_mesh(rig_->skin.mesh.vertices, rig_->skin.mesh.triangles, true);
        skin_ = rig_->skin.mesh.vertices;
        restart_sim();
      }
    }
  }

  void restart_sim() {
    worker_.reset();
    if (!rig_ || rig_->skin.mesh.vertices.rows() == 0) return;
    const model::Scene& s = doc_.scene();
    sim_settings_ = s.simulation;
    try {
      const auto joints = current_joints();
      worker_ = std::make_unique<SimWorker>(*rig_, s.simulation, 1.0 / (s.simulation.fps * s.simulation.substeps),
                                            joints, s.activations_at(time_));
      worker_->set_running(simulate_);
    } catch (const Error& e) {
      log(std::string("error: ") + e.what());
    }
  }

  // Saves the document; "" on success, else the error (also logged).
  std::string save(const std::string& path) {
    try {
      model::save_scene(path, doc_.scene());
      path_ = path;
      saved_version_ = version_;
      std::remove(recovery_.c_str());
      recovery_ = path_ + ".recovery.json";
      remember(path_);
      log("saved " + path);
      return "";
    } catch (const Error& e) {
      log(std::string("error: ") + e.what());
      return e.what();
    }
  }

  // --- messages from other processes (--listen) ---------------------------------------------
  void serve_listener() {
    if (!listener_) return;
    for (auto& r : listener_->take()) {
      std::string reply;
      try {
        reply = answer(r->line, r->origin).dump();
      } catch (const Error& e) {
        reply = json{{"ok", false}, {"error", e.what()}}.dump();
      } catch (const json::exception& e) {  // a value of the wrong type where one was read
        reply = json{{"ok", false}, {"error", r->origin + ": " + e.what()}}.dump();
      }
      r->reply.set_value(reply);
    }
  }

  // One message: a command ("cmd"), an input event ("event", as in event files), a query of the
  // session ("query": "state", "scene" or "skin") or a save ("save": true or a path).
  json answer(const std::string& line, const std::string& origin) {
    json j;
    try {
      j = json::parse(line);
    } catch (const json::exception& e) {  // parse_error, or out_of_range for a huge number
      throw Error(origin + ": malformed JSON (" + std::string(e.what()) + ")");
    }
    if (!j.is_object()) throw Error(origin + ": a message is a JSON object");
    auto done = [](const std::string& error) {
      return error.empty() ? json{{"ok", true}} : json{{"ok", false}, {"error", error}};
    };
    if (j.contains("cmd")) return done(try_command(line, origin));
    if (j.contains("event")) {
      const std::vector<ScriptStep> steps = parse_events(line, origin);
      if (steps.empty()) throw Error(origin + ": empty event");
      const ScriptStep& s = steps.front();
      if (s.kind == ScriptStep::Kind::command) return done(try_command(s.command, origin));
      if (s.kind == ScriptStep::Kind::wait) throw Error(origin + ": \"wait\" is for event files; send messages when you need them");
      if (s.kind == ScriptStep::Kind::screenshot) {
        pending_screenshot_ = s.path;  // taken at the end of this frame
        return {{"ok", true}};
      }
      window_.events().push_back(s.input);
      return {{"ok", true}};
    }
    if (j.contains("save")) {
      const json& v = j["save"];
      std::string path;
      if (v.is_string()) path = v.get<std::string>();
      else if (v.is_boolean() && v.get<bool>()) path = path_.empty() ? std::string("untitled.json") : path_;
      else throw Error(origin + ": \"save\" is true (the document's file) or a path");
      return done(save(path));
    }
    if (j.contains("quit")) {
      // Unsaved changes stay in the recovery file, as when the window is closed.
      if (version_ != saved_version_) autosave();
      window_.request_close();
      return {{"ok", true}};
    }
    if (j.contains("query")) {
      if (!j["query"].is_string()) throw Error(origin + ": \"query\" is " + kQueries);
      const std::string q = j["query"];
      if (q == "scene") return {{"ok", true}, {"scene", json::parse(model::scene_to_json(doc_.scene()))}};
      if (q == "state") {
        json sel = nullptr;
        if (selection_ == Selection::joint && selected_joint_ >= 0)
          sel = {{"joint", doc_.scene().skeleton.joints[size_t(selected_joint_)].name}};
        else if (selection_ == Selection::muscle && selected_muscle_ >= 0)
          sel = {{"muscle", doc_.scene().muscles[size_t(selected_muscle_)].name}};
        else if (selection_ == Selection::skin)
          sel = {{"vertex", selected_vertex_}};
        return {{"ok", true},
                {"file", path_},
                {"unsaved", version_ != saved_version_},
                {"can_undo", doc_.can_undo()},
                {"can_redo", doc_.can_redo()},
                {"time", time_},
                {"playing", playing_},
                {"frame", frame_},
                {"selection", sel},
                {"camera", {{"eye", {camera_.eye().x(), camera_.eye().y(), camera_.eye().z()}},
                            {"target", {camera_.target.x(), camera_.target.y(), camera_.target.z()}}}},
                {"skin_vertices", long(skin_.rows())},
                {"simulation_steps", steps_},
                {"max_penetration", report_.max_penetration},
                {"busy", busy()},
                {"rig_error", rig_error_}};
      }
      if (q == "skin") {
        json out = {{"ok", true}, {"vertices", long(skin_.rows())}};
        if (skin_.rows() > 0) {
          const Vec3 lo = skin_.colwise().minCoeff().transpose(), hi = skin_.colwise().maxCoeff().transpose();
          out["bounds"] = {{lo.x(), lo.y(), lo.z()}, {hi.x(), hi.y(), hi.z()}};
          if (j.contains("positions") && j["positions"] == true) {
            json p = json::array();
            for (long i = 0; i < skin_.rows(); ++i) p.push_back({skin_(i, 0), skin_(i, 1), skin_(i, 2)});
            out["positions"] = p;
          }
        }
        return out;
      }
      if (q == "project") return project_query(j, origin);
      if (q == "handles") {
        const auto g = gizmo();
        if (!g) throw Error(origin + ": handles: no muscle, and no joint with DOFs, is selected (or that layer is hidden)");
        int w = 1, h = 1;
        window_.framebuffer_size(w, h);
        json out = json::object();
        for (const ui::Handle hd : {ui::Handle::rotate_x, ui::Handle::rotate_y, ui::Handle::rotate_z, ui::Handle::scale_x,
                                    ui::Handle::scale_y, ui::Handle::scale_z, ui::Handle::scale_uniform}) {
          const auto px = ui::handle_pixel(*g, camera_, w, h, hd);
          out[ui::handle_name(hd)] = px ? json::array({px->x(), px->y()}) : json(nullptr);
        }
        const auto c = ui::project(camera_, w, h, g->center);
        return {{"ok", true}, {"handles", out}, {"center", c ? json::array({c->x(), c->y()}) : json(nullptr)}};
      }
      throw Error(origin + ": unknown query '" + q + "' (" + kQueries + ")");
    }
    if (j.contains("show")) return show_message(j["show"], origin);
    throw Error(origin + ": a message has \"cmd\" (a command), \"event\", \"query\", \"show\", \"save\" or \"quit\"");
  }

  static constexpr const char* kQueries = "state, scene, skin, project or handles";
  static constexpr const char* kLayers = "skin, muscles, bones, wireframe, anchors, fat";

  // {"query": "project", "point" | "joint" | "muscle": ...}: where a world point, a joint or a
  // muscle's centre (at the current posture) is in the window, in mouse pixels.
  json project_query(const json& j, const std::string& origin) {
    Vec3 p;
    if (j.contains("point")) {
      const json& v = j["point"];
      if (!v.is_array() || v.size() != 3 || !v[0].is_number() || !v[1].is_number() || !v[2].is_number())
        throw Error(origin + ": project: \"point\" is [x, y, z]");
      p = Vec3(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
    } else if (j.contains("joint")) {
      if (!j["joint"].is_string()) throw Error(origin + ": project: \"joint\" is a joint name");
      const int k = doc_.scene().skeleton.find(j["joint"].get<std::string>());
      if (k < 0) throw Error(origin + ": project: joint '" + j["joint"].get<std::string>() + "' does not exist");
      p = current_joints()[size_t(k)].translation();
    } else if (j.contains("muscle")) {
      if (!j["muscle"].is_string()) throw Error(origin + ": project: \"muscle\" is a muscle name");
      const std::string name = j["muscle"];
      const auto& ms = doc_.scene().muscles;
      size_t k = 0;
      while (k < ms.size() && ms[k].name != name) ++k;
      if (k == ms.size()) throw Error(origin + ": project: muscle '" + name + "' does not exist");
      if (!rig_) throw Error(origin + ": project: the rig is not built (" + rig_error_ + ")");
      const auto acts = doc_.scene().activations_at(time_);
      const auto xf = rig_->muscle_transforms(current_joints(), &acts);
      if (k >= xf.size()) throw Error(origin + ": project: the rig is being rebuilt");
      p = xf[k].translation();
    } else {
      throw Error(origin + ": project: give \"point\", \"joint\" or \"muscle\"");
    }
    int w = 1, h = 1;
    window_.framebuffer_size(w, h);
    const auto px = ui::project(camera_, w, h, p);
    return {{"ok", true}, {"world", {p.x(), p.y(), p.z()}}, {"pixel", px ? json::array({px->x(), px->y()}) : json(nullptr)}};
  }

  // {"show": {"skin": false, ...}}: the View menu's layers (a hidden layer is not picked). Every
  // entry is checked before any is applied.
  json show_message(const json& v, const std::string& origin) {
    if (!v.is_object()) throw Error(origin + ": \"show\" is an object such as {\"skin\": false} (" + kLayers + ")");
    std::vector<std::pair<bool*, bool>> set;
    for (auto it = v.begin(); it != v.end(); ++it) {
      bool* flag = it.key() == "skin" ? &show_skin_ : it.key() == "muscles" ? &show_muscles_
                 : it.key() == "bones" ? &show_bones_ : it.key() == "wireframe" ? &wireframe_
                 : it.key() == "anchors" ? &show_anchors_ : it.key() == "fat" ? &show_fat_ : nullptr;
      if (!flag) throw Error(origin + ": show: unknown layer '" + it.key() + "' (" + kLayers + ")");
      if (!it->is_boolean()) throw Error(origin + ": show: '" + it.key() + "' must be true or false");
      set.emplace_back(flag, it->get<bool>());
    }
    for (auto& [flag, on] : set) *flag = on;
    return {{"ok", true}};
  }

  // Where a new scene's unsaved changes go: the user's own state folder
  // ($XDG_STATE_HOME/leman, else ~/.local/state/leman, made if missing), never a folder other
  // users or other sessions' HOME share.
  static std::string untitled_recovery() {
    const char* state = std::getenv("XDG_STATE_HOME");
    const char* home = std::getenv("HOME");
    std::string dir;
    if (state && *state) {
      dir = std::string(state) + "/leman";
    } else if (home && *home) {
      ::mkdir((std::string(home) + "/.local").c_str(), 0755);
      ::mkdir((std::string(home) + "/.local/state").c_str(), 0755);
      dir = std::string(home) + "/.local/state/leman";
    } else {
      return "/tmp/leman-untitled-" + std::to_string(::getuid()) + ".recovery.json";
    }
    ::mkdir(dir.c_str(), 0700);
    return dir + "/untitled.recovery.json";
  }

  // Recent files: $HOME/.config/leman/recent (one path per line, newest first, at most 8).
  static std::string recent_file() {
    const char* home = std::getenv("HOME");
    return home ? std::string(home) + "/.config/leman/recent" : std::string();
  }
  static std::vector<std::string> recent() {
    std::vector<std::string> out;
    const std::string f = recent_file();
    if (f.empty() || !file_exists(f)) return out;
    std::istringstream in(read_file(f));
    std::string line;
    while (std::getline(in, line) && out.size() < 8)
      if (!line.empty()) out.push_back(line);
    return out;
  }
  static void remember(const std::string& path) {
    const std::string f = recent_file();
    if (f.empty() || path.empty()) return;
    std::vector<std::string> list = recent();
    list.erase(std::remove(list.begin(), list.end(), path), list.end());
    list.insert(list.begin(), path);
    if (list.size() > 8) list.resize(8);
    std::string text;
    for (const auto& p : list) text += p + "\n";
    try {
      const std::string dir = parent_dir(f);
      ::mkdir(parent_dir(dir).c_str(), 0755);
      ::mkdir(dir.c_str(), 0755);
      write_file_atomic(f, text);
    } catch (const Error&) {
      // A read-only home is no reason to fail a save.
    }
  }

  void open(const std::string& path) {
    if (busy()) return;
    try {
      model::Scene s = model::load_scene(path);
      worker_.reset();
      doc_ = model::Document(std::move(s));
      path_ = path;
      recovery_ = path_ + ".recovery.json";
      ++version_;
      saved_version_ = version_;
      selection_ = Selection::none;
      time_ = 0;
      playing_ = use_animation_ = false;
      rig_.reset();
      rebuild();
      frame_all();
      remember(path_);
      if (file_exists(recovery_) && mtime(recovery_) >= mtime(path_)) offer_recovery_ = true;
      log("opened " + path);
    } catch (const Error& e) {
      log(std::string("error: ") + e.what());  // the document stays as it was
    }
  }

  // Bakes the animation into a folder and exports it as skin.glb, in the background.
  void export_glb(const std::string& dir) {
    const model::Scene scene = doc_.scene();
    start_job("baking and exporting " + dir + "/skin.glb", false, [scene, dir](const ProgressFn& progress) {
      const model::Rig rig = model::build_rig(scene);
      model::BakeOptions opt;
      opt.out_dir = dir;
      opt.progress = progress;
      model::BakedFrames frames;
      opt.on_frame = [&](int, double t, const Positions& x) {
        frames.times.push_back(t);
        frames.skin.push_back(x);
        frames.joints.push_back(scene.skeleton.forward(model::evaluate(scene.skeleton, scene.animation, t, &scene.pose)));
      };
      frames.fps = model::bake(scene, rig, opt).fps;
      model::write_glb(join_path(dir, "skin.glb"), scene, rig, frames);
    });
  }

  void autosave() {
    try {
      model::save_scene(recovery_, doc_.scene());
      autosaved_version_ = version_;
    } catch (const Error& e) {
      log(std::string("autosave failed: ") + e.what());
    }
  }

  // --- posture ----------------------------------------------------------------------------
  model::Pose current_pose() const {
    const model::Scene& s = doc_.scene();
    if (ik_active_) return ik_pose_;
    if (use_animation_ && !s.animation.keys.empty())
      return model::evaluate(s.skeleton, s.animation, time_, &s.pose);
    return s.pose;
  }
  std::vector<Iso3> current_joints() const { return doc_.scene().skeleton.forward(current_pose()); }

  // --- input ------------------------------------------------------------------------------
  bool script_done() const { return next_step_ >= script_.size() && wait_frames_ == 0; }

  void feed_script() {
    if (wait_frames_ > 0) {
      --wait_frames_;
      return;
    }
    // One input event per frame (so a press and its release are seen on different frames);
    // commands and screenshots run as they come.
    while (next_step_ < script_.size()) {
      const ScriptStep& s = script_[next_step_++];
      if (s.kind == ScriptStep::Kind::wait) {
        wait_frames_ = s.frames;
        return;
      }
      if (s.kind == ScriptStep::Kind::command) {
        command(s.command, s.origin);
        continue;
      }
      if (s.kind == ScriptStep::Kind::screenshot) {
        pending_screenshot_ = s.path;
        return;
      }
      window_.events().push_back(s.input);
      return;
    }
  }

  void process_events() {
    auto& q = window_.events();
    wheel_ = 0;
    while (!q.empty()) {
      const InputEvent e = q.front();
      q.pop_front();
      if (record_) {
        if (frame_ > recorded_frame_) record_ << json{{"event", "wait"}, {"frames", frame_ - recorded_frame_}}.dump() << "\n";
        recorded_frame_ = frame_;
        const std::string line = event_json(e);
        if (!line.empty()) record_ << line << "\n";
      }
      const ui::InputState before = input_;
      ui::apply(e, input_);
      if (e.type == InputEvent::Type::text) window_.text_input(e.text);
      if (e.type == InputEvent::Type::scroll) wheel_ += e.y;
      handle(e, before);
    }
  }

  void handle(const InputEvent& e, const ui::InputState& before) {
    const bool ui_mouse = window_.ui_wants_mouse();
    if (e.type == InputEvent::Type::key && e.press && !window_.ui_wants_keyboard()) {
      const bool ctrl = e.ctrl || input_.ctrl;
      if (ctrl && e.key == 'Z') e.shift ? redo() : undo();
      else if (ctrl && e.key == 'Y') redo();
      else if (ctrl && e.key == 'S') save(path_.empty() ? std::string("untitled.json") : path_);
      else if (ctrl && e.key == 'O') open_open_ = true;
      else if (ctrl && e.key == 'E') export_open_ = true;
      else if (e.key == 32) toggle_play();
      else if (e.key == 'F') frame_selection();
      else if (e.key == 'W') wireframe_ = !wireframe_;
      else if (e.key == 'K') add_key();
      else if (e.key == 'P') {
        simulate_ = !simulate_;
        if (worker_) worker_->set_running(simulate_);
      }
      else if (e.key == 261) delete_selection();
    }
    if (e.type == InputEvent::Type::scroll && !ui_mouse) camera_.distance *= std::pow(0.9, e.y);
    if (e.type == InputEvent::Type::mouse_button && e.press && !ui_mouse) {
      press_x_ = input_.x;
      press_y_ = input_.y;
      dragging_ = true;
      drag_mode_ = e.button == 1 || e.button == 2 || (e.button == 0 && e.shift) ? DragMode::pan : DragMode::orbit;
      // A plain press on a rotate or scale handle of the selected muscle grabs that handle.
      if (e.button == 0 && !e.shift && !e.ctrl && !e.alt) {
        if (const auto g = gizmo()) {
          int w = 1, h = 1;
          window_.framebuffer_size(w, h);
          const ui::Pixel at(input_.x, input_.y);
          const ui::Handle hit = ui::gizmo_hit(*g, camera_, w, h, at);
          if (hit != ui::Handle::none) {
            handle_ = hit;
            handle_gizmo_ = *g;
            handle_press_ = at;
            handle_drag_ = ui::GizmoDrag();
            drag_mode_ = DragMode::handle;
            if (selection_ == Selection::joint) {  // a joint's ring poses it, previewed like IK
              ik_pose_ = current_pose();
              handle_pose_ = ik_pose_;
              ik_active_ = true;
            }
          }
        }
      }
      if (e.button == 0 && (e.ctrl || e.alt)) {
        const Vec3 o = camera_.eye(), d = ray(input_.x, input_.y);
        if (e.ctrl && worker_ && skin_pick_ >= 0) {  // pull the skin
          if (auto hit = picker_->pick(o, d); hit && hit->mesh == skin_pick_) {
            const auto tri = rig_->skin.mesh.triangles.row(hit->triangle);
            const double w[3] = {1 - hit->u - hit->v, hit->u, hit->v};
            pull_vertex_ = tri[w[1] > w[0] && w[1] > w[2] ? 1 : w[2] > w[0] ? 2 : 0];
            pull_depth_ = (hit->point - o).dot(view_dir());
            drag_mode_ = DragMode::pull;
          }
        } else if (e.alt && selected_joint_ > 0) {  // inverse kinematics on the selected joint
          ik_pose_ = current_pose();
          ik_active_ = true;
          pull_depth_ = (current_joints()[size_t(selected_joint_)].translation() - o).dot(view_dir());
          drag_mode_ = DragMode::ik;
        }
      }
      // Shift-drag moves the selected joint or muscle in the view plane (pans with nothing selected).
      if (e.button == 0 && e.shift && !e.ctrl && !e.alt) {
        Vec3 at;
        bool movable = false;
        if (selection_ == Selection::joint && selected_joint_ > 0) {
          at = current_joints()[size_t(selected_joint_)].translation();
          movable = true;
        } else if (selection_ == Selection::muscle && selected_muscle_ >= 0 && rig_) {
          const auto xf = rig_->muscle_transforms(current_joints());
          if (size_t(selected_muscle_) < xf.size()) {
            at = xf[size_t(selected_muscle_)].translation();
            movable = true;
          }
        }
        if (movable) {
          pull_depth_ = (at - camera_.eye()).dot(view_dir());
          move_start_ = point_at_depth(input_.x, input_.y, pull_depth_);
          move_delta_.setZero();
          drag_mode_ = DragMode::move;
        }
      }
    }
    if (e.type == InputEvent::Type::mouse_move && dragging_) {
      const double dx = e.x - before.x, dy = e.y - before.y;
      if (drag_mode_ == DragMode::orbit && (std::abs(input_.x - press_x_) + std::abs(input_.y - press_y_) > 3)) {
        camera_.yaw_deg -= 0.4 * dx;
        camera_.pitch_deg = std::clamp(camera_.pitch_deg + 0.4 * dy, -89.0, 89.0);
      } else if (drag_mode_ == DragMode::pan) {
        const Mat4 v = camera_.view();
        const Vec3 right = v.block<1, 3>(0, 0).transpose(), up = v.block<1, 3>(1, 0).transpose();
        const double k = camera_.distance * 0.0015;
        camera_.target += (-dx * right + dy * up) * k;
      } else if (drag_mode_ == DragMode::pull && worker_) {
        worker_->drag(pull_vertex_, point_at_depth(input_.x, input_.y, pull_depth_));
      } else if (drag_mode_ == DragMode::ik) {
        model::solve_ik(doc_.scene().skeleton, ik_pose_, selected_joint_, point_at_depth(input_.x, input_.y, pull_depth_));
      } else if (drag_mode_ == DragMode::move) {
        move_delta_ = point_at_depth(input_.x, input_.y, pull_depth_) - move_start_;
      } else if (drag_mode_ == DragMode::handle) {
        int w = 1, h = 1;
        window_.framebuffer_size(w, h);
        handle_drag_ = ui::gizmo_drag(handle_gizmo_, camera_, w, h, handle_, handle_press_, ui::Pixel(input_.x, input_.y));
        if (ik_active_ && selection_ == Selection::joint) pose_from_ring();
      }
    }
    if (e.type == InputEvent::Type::mouse_button && !e.press && dragging_) {
      dragging_ = false;
      const bool click = std::abs(input_.x - press_x_) + std::abs(input_.y - press_y_) <= 3;
      if (drag_mode_ == DragMode::pull && worker_) worker_->drag(-1, Vec3::Zero());
      if (drag_mode_ == DragMode::ik) {
        ik_active_ = false;
        commit_pose(ik_pose_);
      } else if (drag_mode_ == DragMode::move) {
        commit_move();
      } else if (drag_mode_ == DragMode::handle) {
        if (ik_active_ && selection_ == Selection::joint) {
          ik_active_ = false;
          if (handle_drag_.angle != 0) commit_pose(ik_pose_);
          handle_drag_ = ui::GizmoDrag();
        } else {
          commit_handle();
        }
        handle_ = ui::Handle::none;
      } else if (click && e.button == 0 && drag_mode_ == DragMode::orbit) {
        pick(input_.x, input_.y);
      }
      drag_mode_ = DragMode::none;
    }
  }

  Vec3 view_dir() const { return (camera_.target - camera_.eye()).normalized(); }

  Vec3 ray(double mx, double my) const {
    int w = 1, h = 1;
    window_.framebuffer_size(w, h);
    const Mat4 inv = (camera_.projection(double(w) / std::max(h, 1)) * camera_.view()).inverse();
    const double x = 2 * mx / std::max(w, 1) - 1, y = 1 - 2 * my / std::max(h, 1);
    Eigen::Vector4d a = inv * Eigen::Vector4d(x, y, -1, 1), b = inv * Eigen::Vector4d(x, y, 1, 1);
    return (b.head<3>() / b[3] - a.head<3>() / a[3]).normalized();
  }

  Vec3 point_at_depth(double mx, double my, double depth) const {
    const Vec3 d = ray(mx, my);
    return camera_.eye() + d * (depth / std::max(d.dot(view_dir()), 1e-6));
  }

  // The Shift-drag as one command: the world move taken into the frame the offset lives in.
  void commit_move() {
    const Vec3 d = move_delta_;
    move_delta_.setZero();
    if (d.norm() < 1e-6) return;
    const model::Scene& s = doc_.scene();
    const auto joints = current_joints();
    auto local = [&](const std::string& joint, const Vec3& p) {
      const int j = s.skeleton.find(joint);
      return j >= 0 ? Vec3(p + joints[size_t(j)].linear().transpose() * d) : p;
    };
    auto arr = [](const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); };
    if (selection_ == Selection::joint && selected_joint_ > 0) {
      const auto& jt = s.skeleton.joints[size_t(selected_joint_)];
      const std::string parent = s.skeleton.joints[size_t(jt.parent)].name;
      command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"offset", arr(local(parent, jt.offset))}});
    } else if (selection_ == Selection::muscle && selected_muscle_ >= 0) {
      const auto& m = s.muscles[size_t(selected_muscle_)];
      json c = {{"cmd", "set_muscle"}, {"muscle", m.name}, {"position", arr(local(m.link, m.position))}};
      if (m.span)  // a spanning muscle follows its attachments: move both
        c["span"] = {{"origin", arr(local(m.link, m.span->origin))},
                     {"insertion_link", m.span->insertion_link},
                     {"insertion", arr(local(m.span->insertion_link, m.span->insertion))},
                     {"activation", m.span->activation}};
      command(c);
    }
  }

  // The rotate / scale handles of the selected muscle at the current posture, or nothing. The
  // axes are the muscle's own (orthonormalised where a spanning muscle stretches them); shapes
  // that cannot take a scale have those handles off.
  std::optional<ui::Gizmo> gizmo() const {
    if (selection_ == Selection::joint) return joint_gizmo();
    if (selection_ != Selection::muscle || selected_muscle_ < 0 || !rig_ || !show_muscles_) return std::nullopt;
    const model::Scene& s = doc_.scene();
    if (size_t(selected_muscle_) >= s.muscles.size()) return std::nullopt;
    const auto acts = s.activations_at(time_);
    const auto xf = rig_->muscle_transforms(current_joints(), &acts);
    if (size_t(selected_muscle_) >= xf.size()) return std::nullopt;
    const Aff3& a = xf[size_t(selected_muscle_)];
    ui::Gizmo g;
    g.center = a.translation();
    const Vec3 x = a.linear().col(0).normalized();
    const Vec3 y = (a.linear().col(1) - a.linear().col(1).dot(x) * x).normalized();
    g.axes.col(0) = x;
    g.axes.col(1) = y;
    g.axes.col(2) = x.cross(y);
    g.rings_from_axes();
    g.radius = ui::gizmo_radius(camera_, g.center);
    const model::Muscle& m = s.muscles[size_t(selected_muscle_)];
    g.axial_scale = !m.sculpted && m.kind == model::MuscleKind::superquadric;
    g.uniform_scale = !m.sculpted;
    return g;
  }

  // A selected joint's handles: a ring per DOF (at most three) about that DOF's axis in the
  // world at the current posture, coloured by the axis it turns about; dragging one poses the
  // joint (within its limits).
  std::optional<ui::Gizmo> joint_gizmo() const {
    const model::Scene& s = doc_.scene();
    if (selected_joint_ < 0 || size_t(selected_joint_) >= s.skeleton.joints.size() || !show_bones_) return std::nullopt;
    const model::Joint& jt = s.skeleton.joints[size_t(selected_joint_)];
    if (jt.dofs.empty()) return std::nullopt;
    const model::Pose pose = current_pose();
    const auto joints = s.skeleton.forward(pose);
    Mat3 frame = (jt.parent >= 0 ? Mat3(joints[size_t(jt.parent)].linear()) : Mat3::Identity()) *
                 model::euler_xyz_deg(jt.rest_rotation);
    ui::Gizmo g;
    g.center = joints[size_t(selected_joint_)].translation();
    g.axes = joints[size_t(selected_joint_)].linear();
    g.rings.clear();
    g.ring_colors.clear();
    const long off = s.skeleton.dof_offset(selected_joint_);
    for (size_t d = 0; d < jt.dofs.size() && d < 3; ++d) {
      const int k = jt.dofs[d].axis == 'x' ? 0 : jt.dofs[d].axis == 'y' ? 1 : 2;
      g.rings.push_back(frame.col(k));
      g.ring_colors.push_back(k);
      frame = frame * model::axis_rotation_deg(jt.dofs[d].axis, pose.dofs[off + long(d)]);
    }
    g.radius = 0.6 * ui::gizmo_radius(camera_, g.center);
    g.axial_scale = g.uniform_scale = false;
    return g;
  }

  // The handles following a drag in progress: turned, and stretched with the muscle.
  ui::Gizmo moved_gizmo() const {
    ui::Gizmo g = handle_gizmo_;
    g.axes = handle_drag_.rotation * g.axes;
    for (Vec3& r : g.rings) r = handle_drag_.rotation * r;
    return g;
  }

  // The selected joint's DOF under the dragged ring: its value at the press plus the angle
  // swept, within its limits.
  void pose_from_ring() {
    const model::Scene& s = doc_.scene();
    const int k = handle_ == ui::Handle::rotate_x ? 0 : handle_ == ui::Handle::rotate_y ? 1 : 2;
    if (selected_joint_ < 0 || size_t(selected_joint_) >= s.skeleton.joints.size()) return;
    const model::Joint& jt = s.skeleton.joints[size_t(selected_joint_)];
    if (size_t(k) >= jt.dofs.size()) return;
    const long i = s.skeleton.dof_offset(selected_joint_) + k;
    ik_pose_ = handle_pose_;
    ik_pose_.dofs[i] = std::clamp(handle_pose_.dofs[i] + handle_drag_.angle * 180.0 / M_PI, jt.dofs[size_t(k)].min_deg,
                                  jt.dofs[size_t(k)].max_deg);
  }

  // A handle drag as one set_muscle: the world rotation taken into the link frame (new Euler
  // angles, the ones nearest the old), or the muscle's semi-axes (or blobby keys) scaled.
  void commit_handle() {
    const ui::GizmoDrag d = handle_drag_;
    handle_drag_ = ui::GizmoDrag();
    if (selection_ != Selection::muscle || selected_muscle_ < 0) return;
    const model::Scene& s = doc_.scene();
    if (size_t(selected_muscle_) >= s.muscles.size()) return;
    const model::Muscle& m = s.muscles[size_t(selected_muscle_)];
    auto arr = [](const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); };
    json c = {{"cmd", "set_muscle"}, {"muscle", m.name}};
    if (!(d.rotation - Mat3::Identity()).isZero(1e-9)) {
      const int link = s.skeleton.find(m.link);
      const Mat3 L = link >= 0 ? Mat3(current_joints()[size_t(link)].linear()) : Mat3::Identity();
      c["rotation"] = arr(model::euler_xyz_deg_of(L.transpose() * d.rotation * L * model::euler_xyz_deg(m.rotation), m.rotation));
    } else if (!(d.scale - Vec3::Ones()).isZero(1e-9)) {
      if (m.kind == model::MuscleKind::superquadric) {
        c["axes"] = arr(m.shape.axes.cwiseProduct(d.scale));
      } else {  // blobby: uniform only, centres and radii about the muscle's origin
        json keys = json::array();
        for (const auto& k : m.blobby.keys)
          keys.push_back({{"centre", arr(k.centre * d.scale.x())}, {"radius", k.radius * d.scale.x()}, {"weight", k.weight}});
        c["keys"] = keys;
      }
    } else {
      return;
    }
    command(c);
  }

  // The optional overlays, for at most ~4 000 skin vertices spread over the skin: each vertex's
  // connective-tissue anchor (a line to it, brighter where the tissue is stiffer; pinned
  // vertices to their pin target, in orange), and the fat (from the nearest muscle surface out
  // by the vertex's fat thickness, in yellow: the layer the skin rests on).
  void overlay_lines(const std::vector<Iso3>& joints, std::vector<ui::GizmoLine>& out) const {
    if (!rig_ || skin_.rows() == 0 || (!show_anchors_ && !show_fat_)) return;
    const model::SkinRest& r = rig_->skin;
    const long n = std::min<long>(skin_.rows(), r.mesh.vertices.rows());
    const long stride = std::max<long>(1, n / 4000);
    if (show_anchors_ && r.anchor_link.size() >= n && r.tissue_stiffness.size() >= n) {
      const double top = std::max(r.tissue_stiffness.head(n).maxCoeff(), 1e-12);
      for (long i = 0; i < n; i += stride) {
        const Vec3 p = skin_.row(i);
        if (r.pin_link.size() > i && r.pin_link[i] >= 0 && size_t(r.pin_link[i]) < joints.size()) {
          out.push_back({p, joints[size_t(r.pin_link[i])] * Vec3(r.pin_local.row(i)), {1.0f, 0.55f, 0.15f, 0.9f}});
          continue;
        }
        if (r.anchor_link[i] < 0 || size_t(r.anchor_link[i]) >= joints.size()) continue;
        const float k = float(0.25 + 0.75 * r.tissue_stiffness[i] / top);
        out.push_back({p, joints[size_t(r.anchor_link[i])] * Vec3(r.anchor_local.row(i)), {0.30f, 0.85f, 0.85f, k}});
      }
    }
    if (show_fat_ && r.fat.size() >= n && !rig_->muscle_sets.empty()) {
      Positions at(n / stride + 1, 3);
      long m = 0;
      for (long i = 0; i < n; i += stride) at.row(m++) = skin_.row(i);
      at.conservativeResize(m, 3);
      VecX d;
      Positions g;
      VecXi which;
      const auto acts = doc_.scene().activations_at(time_);
      rig_->muscles_at(joints, &acts).query(at, d, g, which);
      for (long k = 0, i = 0; k < m; ++k, i += stride) {
        if (which[k] < 0) continue;
        const Vec3 nrm = g.row(k).normalized();
        const Vec3 surface = Vec3(at.row(k)) - d[k] * nrm;
        out.push_back({surface, surface + r.fat[i] * nrm, {0.98f, 0.85f, 0.25f, 0.9f}});
      }
    }
  }

  // The joints as drawn: a joint being Shift-dragged shows where it will go.
  std::vector<Iso3> drawn_joints() const {
    if (drag_mode_ != DragMode::move || selection_ != Selection::joint || selected_joint_ <= 0)
      return current_joints();
    model::Skeleton sk = doc_.scene().skeleton;
    const auto joints = sk.forward(current_pose());
    auto& jt = sk.joints[size_t(selected_joint_)];
    jt.offset += joints[size_t(jt.parent)].linear().transpose() * move_delta_;
    return sk.forward(current_pose());
  }

  // What a click at (mx, my) selects: joints, then bones (both drawn over everything; a bone
  // selects the joint whose link it is), then the nearest visible skin or muscle surface.
  void pick(double mx, double my) {
    const Vec3 o = camera_.eye(), d = ray(mx, my);
    const model::Skeleton& sk = doc_.scene().skeleton;
    const auto joints = current_joints();
    const double tol = 0.012 * camera_.distance;
    if (show_bones_) {
      int best_joint = -1;
      double best_t = 1e300;
      for (size_t j = 0; j < joints.size(); ++j) {
        const Vec3 c = joints[j].translation();
        const double t = (c - o).dot(d);
        if (t > 0 && (o + t * d - c).norm() < tol && t < best_t) {
          best_t = t;
          best_joint = int(j);
        }
      }
      // Bones: the closest approach of the ray to each segment, within half the joint tolerance.
      for (size_t j = 0; j < joints.size() && best_joint < 0; ++j) {
        const int parent = j < sk.joints.size() ? sk.joints[j].parent : -1;
        if (parent < 0) continue;
        const Vec3 a = joints[size_t(parent)].translation(), b = joints[j].translation();
        const Vec3 u = b - a;
        const double uu = u.dot(u), ud = u.dot(d);
        const double den = uu - ud * ud;  // |d| = 1
        if (uu < 1e-12 || den < 1e-12) continue;
        const Vec3 w = a - o;
        const double s = std::clamp((ud * w.dot(d) - w.dot(u)) / den, 0.0, 1.0);
        const Vec3 q = a + s * u;
        const double t = (q - o).dot(d);
        if (t > 0 && (o + t * d - q).norm() < 0.5 * tol && t < best_t) {
          best_t = t;
          best_joint = parent;
        }
      }
      if (best_joint >= 0) {
        select(Selection::joint, best_joint);
        return;
      }
    }
    // The nearest surface that is shown: hidden layers let the ray through.
    Vec3 from = o;
    for (int layer = 0; layer < 64; ++layer) {
      const auto hit = picker_->pick(from, d);
      if (!hit) break;
      if (hit->mesh == skin_pick_) {
        if (show_skin_) {
          const auto tri = rig_->skin.mesh.triangles.row(hit->triangle);
          const double w[3] = {1 - hit->u - hit->v, hit->u, hit->v};
          selected_vertex_ = tri[w[1] > w[0] && w[1] > w[2] ? 1 : w[2] > w[0] ? 2 : 0];
          select(Selection::skin, int(selected_vertex_));
          return;
        }
      } else if (show_muscles_) {
        for (size_t m = 0; m < muscle_pick_.size(); ++m)
          if (muscle_pick_[m] == hit->mesh) {
            select(Selection::muscle, int(m));
            return;
          }
      }
      from = hit->point + d * (1e-6 * std::max(1.0, camera_.distance));
    }
    select(Selection::none, -1);
  }

  void select(Selection s, int index) {
    selection_ = s;
    if (s == Selection::joint) selected_joint_ = index;
    if (s == Selection::muscle) {
      selected_muscle_ = index;
      selected_joint_ = doc_.scene().skeleton.find(doc_.scene().muscles[size_t(index)].link);
    }
  }

  // --- actions ----------------------------------------------------------------------------
  void toggle_play() {
    playing_ = !playing_;
    if (playing_) use_animation_ = true;
  }

  void add_key() {
    const model::Scene& s = doc_.scene();
    if (use_animation_ && !s.animation.keys.empty()) commit_pose(current_pose());
    command(json{{"cmd", "add_key"}, {"time", time_}});
  }

  void commit_pose(const model::Pose& p) {
    const auto& sk = doc_.scene().skeleton;
    json joints = json::object();
    for (size_t j = 0; j < sk.joints.size(); ++j) {
      if (sk.joints[j].dofs.empty()) continue;
      std::vector<double> v;
      for (size_t d = 0; d < sk.joints[j].dofs.size(); ++d) v.push_back(p.dofs[sk.dof_offset(int(j)) + long(d)]);
      joints[sk.joints[j].name] = v;
    }
    if (command(json{{"cmd", "set_pose"}, {"joints", joints}})) use_animation_ = false;
  }

  void delete_selection() {
    const model::Scene& s = doc_.scene();
    if (selection_ == Selection::muscle && selected_muscle_ >= 0)
      command(json{{"cmd", "remove_muscle"}, {"name", s.muscles[size_t(selected_muscle_)].name}});
    else if (selection_ == Selection::joint && selected_joint_ > 0)
      command(json{{"cmd", "remove_joint"}, {"name", s.skeleton.joints[size_t(selected_joint_)].name}});
    selection_ = Selection::none;
  }

  // F: the camera frames the selection (a joint with its bones, a muscle, a skin vertex and its
  // surroundings), or everything when nothing is selected; it keeps its direction.
  void frame_selection() {
    Box3 box;
    const auto joints = current_joints();
    const model::Skeleton& sk = doc_.scene().skeleton;
    if (selection_ == Selection::joint && selected_joint_ >= 0 && size_t(selected_joint_) < joints.size()) {
      box.extend(joints[size_t(selected_joint_)].translation());
      for (size_t j = 0; j < sk.joints.size() && j < joints.size(); ++j)
        if (sk.joints[j].parent == selected_joint_ || int(j) == sk.joints[size_t(selected_joint_)].parent)
          box.extend(joints[j].translation());
    } else if (selection_ == Selection::muscle && selected_muscle_ >= 0 && size_t(selected_muscle_) < muscle_world_.size()) {
      const Positions& v = muscle_world_[size_t(selected_muscle_)];
      for (long i = 0; i < v.rows(); ++i) box.extend(Vec3(v.row(i)));
    } else if (selection_ == Selection::skin && selected_vertex_ >= 0 && selected_vertex_ < skin_.rows()) {
      box.extend(Vec3(skin_.row(selected_vertex_)));
    }
    if (box.empty()) return frame_all();
    box = box.padded(0.05);
    const double yaw = camera_.yaw_deg, pitch = camera_.pitch_deg;
    camera_ = ui::Camera::framing(box, yaw, pitch);
  }

  void frame_all() {
    Box3 box;
    for (const auto& j : current_joints()) box.extend(j.translation());
    for (long i = 0; i < skin_.rows(); ++i) box.extend(Vec3(skin_.row(i)));
    if (box.empty()) box.extend(Vec3::Zero());
    box = box.padded(0.1);
    camera_ = ui::Camera::framing(box, camera_.yaw_deg == 0 ? 25 : camera_.yaw_deg, 15);
  }

  void screenshot(const std::string& path) {
    int w = 0, h = 0;
    window_.framebuffer_size(w, h);
    try {
      ui::write_png(path, w, h, window_.read_rgba());
      log("screenshot " + path);
    } catch (const Error& e) {
      log(std::string("error: ") + e.what());
    }
  }

  void log(const std::string& line) {
    messages_.push_back(line);
    if (messages_.size() > 200) messages_.erase(messages_.begin());
    std::fprintf(stderr, "leman view: %s\n", line.c_str());
  }

  // --- per frame --------------------------------------------------------------------------
  void update() {
    const model::Scene& s = doc_.scene();
    const double duration = s.animation.duration();
    if (playing_ && duration > 0) {
      time_ += 1.0 / s.simulation.fps;
      if (time_ > duration) time_ = 0;
    }
    if (worker_) {
      worker_->set_target(current_joints(), s.activations_at(time_));
      worker_->set_running(simulate_);
      worker_->snapshot(skin_, report_, steps_);
      if (skin_pick_ >= 0) picker_->update(skin_pick_, skin_);
    }
    // The muscles placed for this frame, once: the picker (by transform) and the drawing share
    // the placement.
    muscle_world_.clear();
    if (rig_) {
      const auto acts = s.activations_at(time_);
      const auto xf = rig_->muscle_transforms(current_joints(), &acts);
      for (size_t m = 0; m < muscle_local_.size() && m < xf.size(); ++m) {
        Aff3 t = xf[m];
        if (drag_mode_ == DragMode::move && selection_ == Selection::muscle && int(m) == selected_muscle_)
          t.pretranslate(move_delta_);  // shows where the Shift-drag puts it
        if (drag_mode_ == DragMode::handle && selection_ == Selection::muscle && int(m) == selected_muscle_)
          t = handle_drag_.transform(handle_gizmo_) * t;
        Positions v = muscle_local_[m].vertices;
        for (long i = 0; i < v.rows(); ++i) v.row(i) = (t * Vec3(v.row(i))).transpose();
        if (muscle_pick_[m] >= 0) picker_->set_transform(muscle_pick_[m], t);
        muscle_world_.push_back(std::move(v));
      }
    }
  }

  void draw() {
    int w = 0, h = 0;
    window_.framebuffer_size(w, h);
    const model::Scene& s = doc_.scene();
    ui::SceneView view;
    const auto joints = drawn_joints();
    if (rig_ && skin_.rows() > 0 && show_skin_) {
      view.skin.vertices = skin_;
      view.skin.triangles = rig_->skin.mesh.triangles;
      view.skin.color = Eigen::Vector4f(0.93f, 0.80f, 0.70f, 1.0f);
    }
    view.skin_alpha = skin_alpha_;
    view.muscle_alpha = muscle_alpha_;
    view.wireframe = wireframe_;
    overlay_lines(joints, view.lines);
    if (rig_ && show_muscles_) {
      for (size_t m = 0; m < muscle_local_.size() && m < muscle_world_.size(); ++m) {
        ui::DrawMesh dm;
        dm.vertices = muscle_world_[m];
        dm.triangles = muscle_local_[m].triangles;
        dm.color = selection_ == Selection::muscle && int(m) == selected_muscle_ ? Eigen::Vector4f(0.95f, 0.85f, 0.35f, 1)
                                                                                  : muscle_colour(m);
        view.muscles.push_back(std::move(dm));
      }
    }
    if (show_bones_)
      for (size_t j = 0; j < s.skeleton.joints.size(); ++j) {
        view.joints.push_back(joints[j].translation());
        if (s.skeleton.joints[j].parent >= 0)
          view.bones.emplace_back(joints[size_t(s.skeleton.joints[j].parent)].translation(), joints[j].translation());
      }
    if (drag_mode_ == DragMode::handle && selection_ == Selection::joint) {
      if (const auto g = gizmo()) view.handles = ui::gizmo_lines(*g, camera_, handle_);
    } else if (drag_mode_ == DragMode::handle) {
      view.handles = ui::gizmo_lines(moved_gizmo(), camera_, handle_);
    } else if (const auto g = gizmo()) {
      ui::Handle hover = ui::Handle::none;
      if (!dragging_ && !window_.ui_wants_mouse()) hover = ui::gizmo_hit(*g, camera_, w, h, ui::Pixel(input_.x, input_.y));
      view.handles = ui::gizmo_lines(*g, camera_, hover);
    }
    // The selected joint or skin vertex is ringed, on top of everything.
    Vec3 marked;
    bool mark = false;
    if (selection_ == Selection::joint && selected_joint_ >= 0 && size_t(selected_joint_) < joints.size() && show_bones_) {
      marked = joints[size_t(selected_joint_)].translation();
      mark = true;
    } else if (selection_ == Selection::skin && selected_vertex_ >= 0 && selected_vertex_ < skin_.rows()) {
      marked = skin_.row(selected_vertex_).transpose();
      mark = true;
    }
    if (mark)
      ui::add_screen_circle(view.handles, camera_, marked, 0.12 * ui::gizmo_radius(camera_, marked),
                            {1.0f, 0.88f, 0.20f, 1.0f}, 24);
    double floor = 0;
    if (skin_.rows() > 0) floor = skin_.col(1).minCoeff();
    for (const auto& j : joints) floor = std::min(floor, j.translation().y());
    view.floor_y = floor - 0.02;
    try {
      renderer_->draw(view, camera_, w, h);
    } catch (const Error& e) {
      log(std::string("error: ") + e.what());
    }
    window_.begin_frame(input_, wheel_);
    panels();
  }

  // --- panels -----------------------------------------------------------------------------
  void panels() {
    panel_windows();
    if (!deferred_.is_null()) {
      const json c = std::move(deferred_);
      deferred_ = nullptr;
      command(c);
    }
  }

  void panel_windows() {
    const model::Scene& s = doc_.scene();
    if (ImGui::BeginMainMenuBar()) {
      if (ImGui::BeginMenu("File")) {
        if (ImGui::MenuItem("Save", "Ctrl+S")) save(path_.empty() ? std::string("untitled.json") : path_);
        if (ImGui::MenuItem("Open...", "Ctrl+O")) open_open_ = true;
        if (ImGui::BeginMenu("Open recent")) {
          for (const auto& r : recent())
            if (ImGui::MenuItem(r.c_str())) open_request_ = r;
          ImGui::EndMenu();
        }
        if (ImGui::MenuItem("Save as...")) save_as_open_ = true;
        if (ImGui::MenuItem("Export glTF (bake)...", "Ctrl+E")) export_open_ = true;
        if (ImGui::MenuItem("Quit")) quit_requested_ = true;
        ImGui::EndMenu();
      }
      if (ImGui::BeginMenu("Edit")) {
        if (ImGui::MenuItem("Undo", "Ctrl+Z", false, doc_.can_undo())) undo();
        if (ImGui::MenuItem("Redo", "Ctrl+Y", false, doc_.can_redo())) redo();
        ImGui::EndMenu();
      }
      if (ImGui::BeginMenu("View")) {
        ImGui::MenuItem("Skin", nullptr, &show_skin_);
        ImGui::MenuItem("Muscles", nullptr, &show_muscles_);
        ImGui::MenuItem("Bones", nullptr, &show_bones_);
        ImGui::MenuItem("Wireframe", "W", &wireframe_);
        ImGui::SliderFloat("skin opacity", &skin_alpha_, 0.0f, 1.0f);
        ImGui::SliderFloat("muscle opacity", &muscle_alpha_, 0.1f, 1.0f);
        ImGui::MenuItem("Tissue anchors", nullptr, &show_anchors_);
        ImGui::MenuItem("Fat offset", nullptr, &show_fat_);
        if (ImGui::MenuItem("Frame selection", "F")) frame_selection();
        if (ImGui::MenuItem("Frame all")) frame_all();
        ImGui::EndMenu();
      }
      ImGui::Text("   %s%s", path_.empty() ? "untitled" : path_.c_str(), version_ != saved_version_ ? " *" : "");
      ImGui::EndMainMenuBar();
    }
    outliner(s);
    properties(s);
    timeline(s);
    simulation(s);
    messages();
    popups();
  }

  void outliner(const model::Scene& s) {
    ImGui::SetNextWindowPos(ImVec2(8, 28), ImGuiCond_FirstUseEver);
    ImGui::SetNextWindowSize(ImVec2(230, 300), ImGuiCond_FirstUseEver);
    ImGui::Begin("Outliner");
    std::vector<std::vector<int>> kids(s.skeleton.joints.size());
    for (size_t j = 1; j < s.skeleton.joints.size(); ++j) kids[size_t(s.skeleton.joints[j].parent)].push_back(int(j));
    std::function<void(int)> node = [&](int j) {
      const auto& jt = s.skeleton.joints[size_t(j)];
      ImGuiTreeNodeFlags f = ImGuiTreeNodeFlags_DefaultOpen | ImGuiTreeNodeFlags_OpenOnArrow;
      if (selection_ == Selection::joint && selected_joint_ == j) f |= ImGuiTreeNodeFlags_Selected;
      const bool open = ImGui::TreeNodeEx(("joint " + jt.name).c_str(), f);
      if (ImGui::IsItemClicked()) select(Selection::joint, j);
      if (open) {
        for (size_t m = 0; m < s.muscles.size(); ++m)
          if (s.muscles[m].link == jt.name) {
            const bool sel = selection_ == Selection::muscle && selected_muscle_ == int(m);
            if (ImGui::Selectable(("  muscle " + s.muscles[m].name).c_str(), sel)) select(Selection::muscle, int(m));
          }
        for (int k : kids[size_t(j)]) node(k);
        ImGui::TreePop();
      }
    };
    if (!s.skeleton.joints.empty()) node(0);
    ImGui::End();
  }

  void properties(const model::Scene& s) {
    ImGui::SetNextWindowPos(ImVec2(8, 336), ImGuiCond_FirstUseEver);
    ImGui::SetNextWindowSize(ImVec2(300, 330), ImGuiCond_FirstUseEver);
    ImGui::Begin("Properties");
    if (selection_ == Selection::joint && selected_joint_ >= 0) {
      const auto& jt = s.skeleton.joints[size_t(selected_joint_)];
      ImGui::Text("joint %s", jt.name.c_str());
      const model::Pose pose = current_pose();
      for (size_t d = 0; d < jt.dofs.size(); ++d) {
        float v = float(pose.dofs[s.skeleton.dof_offset(selected_joint_) + long(d)]);
        const std::string label = std::string("rotate ") + jt.dofs[d].axis;
        if (ImGui::SliderFloat(label.c_str(), &v, float(jt.dofs[d].min_deg), float(jt.dofs[d].max_deg), "%.1f deg") ||
            ImGui::IsItemDeactivatedAfterEdit()) {
          if (!ImGui::IsItemActive()) {
            command(json{{"cmd", "set_dof"}, {"joint", jt.name}, {"axis", std::string(1, jt.dofs[d].axis)}, {"value", v}});
            use_animation_ = false;
          }
        }
      }
      // The joint's place on its parent and its DOF limits (set_joint on release).
      float off[3] = {float(jt.offset.x()), float(jt.offset.y()), float(jt.offset.z())};
      ImGui::DragFloat3("offset", off, 0.001f, -10.0f, 10.0f, "%.3f m");
      if (ImGui::IsItemDeactivatedAfterEdit())
        command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"offset", {off[0], off[1], off[2]}}});
      // Re-parent (set_joint parent): any joint but this one and those below it. The command
      // runs after the panels, which still read this joint.
      if (jt.parent >= 0 && ImGui::BeginCombo("parent", s.skeleton.joints[size_t(jt.parent)].name.c_str())) {
        for (size_t k = 0; k < s.skeleton.joints.size(); ++k) {
          bool below = false;
          for (int a = int(k); a >= 0 && !below; a = s.skeleton.joints[size_t(a)].parent) below = a == selected_joint_;
          if (below) continue;
          if (ImGui::Selectable(s.skeleton.joints[k].name.c_str(), int(k) == jt.parent) && int(k) != jt.parent)
            deferred_ = json{{"cmd", "set_joint"}, {"name", jt.name}, {"parent", s.skeleton.joints[k].name}};
        }
        ImGui::EndCombo();
      }
      // DOFs: axis and limits each, added and removed (set_joint; new axes drop their keys).
      auto dofs_json = [&](size_t skip) {
        json dofs = json::array();
        for (size_t k = 0; k < jt.dofs.size(); ++k)
          if (k != skip)
            dofs.push_back({{"axis", std::string(1, jt.dofs[k].axis)}, {"min", jt.dofs[k].min_deg}, {"max", jt.dofs[k].max_deg}});
        return dofs;
      };
      for (size_t d = 0; d < jt.dofs.size(); ++d) {
        ImGui::PushID(int(d));
        int axis = jt.dofs[d].axis - 'x';
        ImGui::SetNextItemWidth(48);
        if (ImGui::Combo("##axis", &axis, "x\0y\0z\0")) {
          json dofs = dofs_json(size_t(-1));
          dofs[d]["axis"] = std::string(1, char('x' + axis));
          command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"dofs", dofs}});
        }
        ImGui::SameLine();
        float lim[2] = {float(jt.dofs[d].min_deg), float(jt.dofs[d].max_deg)};
        ImGui::SetNextItemWidth(150);
        ImGui::DragFloat2("limits", lim, 0.5f, -720.0f, 720.0f, "%.1f deg");
        if (ImGui::IsItemDeactivatedAfterEdit()) {
          json dofs = dofs_json(size_t(-1));
          dofs[d]["min"] = lim[0];
          dofs[d]["max"] = lim[1];
          command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"dofs", dofs}});
        }
        ImGui::SameLine();
        if (ImGui::SmallButton("-")) command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"dofs", dofs_json(d)}});
        ImGui::PopID();
      }
      if (jt.dofs.size() < 3 && ImGui::Button("Add DOF")) {
        json dofs = dofs_json(size_t(-1));
        char free_axis = 'z';
        for (char a : {'z', 'y', 'x'}) {
          bool used = false;
          for (const auto& d : jt.dofs) used = used || d.axis == a;
          if (!used) {
            free_axis = a;
            break;
          }
        }
        dofs.push_back({{"axis", std::string(1, free_axis)}, {"min", -90}, {"max", 90}});
        command(json{{"cmd", "set_joint"}, {"name", jt.name}, {"dofs", dofs}});
      }
      ImGui::TextDisabled("Shift-drag in the view moves the joint");
      ImGui::Separator();
      static char child[64] = "joint";
      ImGui::InputText("new joint", child, sizeof child);
      if (ImGui::Button("Add child joint"))
        command(json{{"cmd", "add_joint"}, {"name", std::string(child)}, {"parent", jt.name},
                     {"offset", {0.2, 0, 0}}, {"dofs", {{{"axis", "z"}, {"min", -90}, {"max", 90}}}}});
      if (ImGui::Button("Add muscle on this link"))
        deferred_ = json{{"cmd", "add_muscle"}, {"name", jt.name + "_muscle" + std::to_string(s.muscles.size())},
                         {"link", jt.name}, {"axes", {0.08, 0.035, 0.035}}, {"position", {0.08, 0, 0}}};
      ImGui::SameLine();
      if (ImGui::Button("Add blobby muscle"))  // two soft keys along the link
        deferred_ = json{{"cmd", "add_muscle"}, {"name", jt.name + "_blob" + std::to_string(s.muscles.size())},
                         {"kind", "blobby"}, {"link", jt.name}, {"position", {0.08, 0, 0}}, {"threshold", 0.5},
                         {"keys", {{{"centre", {-0.03, 0, 0}}, {"radius", 0.06}, {"weight", 1.0}},
                                   {{"centre", {0.03, 0, 0}}, {"radius", 0.05}, {"weight", 1.0}}}}};
      static float pin_radius = 0.03f;
      ImGui::SliderFloat("pin radius", &pin_radius, 0.005f, 0.2f, "%.3f m");
      if (ImGui::Button("Pin skin to this joint")) command(json{{"cmd", "add_pin"}, {"joint", jt.name}, {"radius", pin_radius}});
      if (selected_joint_ > 0 && ImGui::Button("Delete joint")) delete_selection();
    } else if (selection_ == Selection::muscle && selected_muscle_ >= 0) {
      const auto& m = s.muscles[size_t(selected_muscle_)];
      ImGui::Text("muscle %s (%s) on %s", m.name.c_str(), m.kind == model::MuscleKind::blobby ? "blobby" : "superquadric",
                  m.link.c_str());
      if (m.kind == model::MuscleKind::superquadric && !m.sculpted) {
        float axes[3] = {float(m.shape.axes.x()), float(m.shape.axes.y()), float(m.shape.axes.z())};
        ImGui::DragFloat3("semi-axes", axes, 0.001f, 0.005f, 1.0f, "%.3f m");
        if (ImGui::IsItemDeactivatedAfterEdit())
          command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"axes", {axes[0], axes[1], axes[2]}}});
        float ex[2] = {float(m.shape.e1), float(m.shape.e2)};
        ImGui::DragFloat2("exponents", ex, 0.01f, float(implicit::kMinExponent), float(implicit::kMaxExponent), "%.2f");
        if (ImGui::IsItemDeactivatedAfterEdit())
          command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"exponents", {ex[0], ex[1]}}});
      }
      if (m.kind == model::MuscleKind::blobby && !m.sculpted) {
        auto keys_json = [&](size_t skip) {
          json keys = json::array();
          for (size_t k = 0; k < m.blobby.keys.size(); ++k)
            if (k != skip) {
              const auto& b = m.blobby.keys[k];
              keys.push_back({{"centre", {b.centre.x(), b.centre.y(), b.centre.z()}}, {"radius", b.radius}, {"weight", b.weight}});
            }
          return keys;
        };
        float th = float(m.blobby.threshold);
        ImGui::SliderFloat("threshold", &th, 0.01f, 0.99f, "%.2f");
        if (ImGui::IsItemDeactivatedAfterEdit()) command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"threshold", th}});
        for (size_t k = 0; k < m.blobby.keys.size(); ++k) {
          ImGui::PushID(int(k));
          const auto& b = m.blobby.keys[k];
          float c3[3] = {float(b.centre.x()), float(b.centre.y()), float(b.centre.z())};
          float rw[2] = {float(b.radius), float(b.weight)};
          ImGui::Text("key %zu", k);
          ImGui::SameLine();
          const bool remove = m.blobby.keys.size() > 1 && ImGui::SmallButton("remove");
          ImGui::DragFloat3("centre", c3, 0.001f, -2.0f, 2.0f, "%.3f m");
          bool edited = ImGui::IsItemDeactivatedAfterEdit();
          ImGui::DragFloat2("radius, weight", rw, 0.001f, 0.001f, 10.0f, "%.3f");
          edited = edited || ImGui::IsItemDeactivatedAfterEdit();
          if (remove) {
            command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"keys", keys_json(k)}});
          } else if (edited) {
            json keys = keys_json(size_t(-1));
            keys[k] = {{"centre", {c3[0], c3[1], c3[2]}}, {"radius", rw[0]}, {"weight", rw[1]}};
            command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"keys", keys}});
          }
          ImGui::PopID();
        }
        if (ImGui::Button("Add key")) {
          json keys = keys_json(size_t(-1));
          const auto& b = m.blobby.keys.back();
          keys.push_back({{"centre", {b.centre.x() + 0.5 * b.radius, b.centre.y(), b.centre.z()}},
                          {"radius", b.radius}, {"weight", b.weight}});
          command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"keys", keys}});
        }
      }
      float pos[3] = {float(m.position.x()), float(m.position.y()), float(m.position.z())};
      ImGui::DragFloat3("position", pos, 0.001f, -2.0f, 2.0f, "%.3f m");
      if (ImGui::IsItemDeactivatedAfterEdit())
        command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"position", {pos[0], pos[1], pos[2]}}});
      float rot[3] = {float(m.rotation.x()), float(m.rotation.y()), float(m.rotation.z())};
      ImGui::DragFloat3("rotation", rot, 0.5f, -360.0f, 360.0f, "%.1f deg");
      if (ImGui::IsItemDeactivatedAfterEdit())
        command(json{{"cmd", "set_muscle"}, {"muscle", m.name}, {"rotation", {rot[0], rot[1], rot[2]}}});
      ImGui::TextDisabled("Shift-drag in the view moves the muscle");
      static float radius = 0.02f, strength = 0.6f;
      ImGui::SliderFloat("brush radius", &radius, 0.005f, 0.1f, "%.3f m");
      ImGui::SliderFloat("brush strength", &strength, 0.05f, 1.0f);
      ImGui::Text("brushes act at the muscle's centre; pick a skin point for a placed stroke");
      for (const char* brush : {"add", "subtract", "smooth"}) {
        if (ImGui::Button(brush)) {
          const auto joints = current_joints();
          const auto xf = rig_ ? rig_->muscle_transforms(joints) : std::vector<Aff3>();
          Vec3 c = xf.size() > size_t(selected_muscle_) ? Vec3(xf[size_t(selected_muscle_)].translation()) : Vec3::Zero();
          if (brush_point_set_) c = brush_point_;
          command(json{{"cmd", "sculpt"}, {"muscle", m.name}, {"brush", brush}, {"centre", {c.x(), c.y(), c.z()}},
                       {"radius", radius}, {"strength", strength}});
        }
        ImGui::SameLine();
      }
      ImGui::NewLine();
      if (ImGui::Button("Delete muscle")) delete_selection();
    } else if (selection_ == Selection::skin && rig_ && selected_vertex_ < rig_->skin.mesh.vertices.rows()) {
      const long v = selected_vertex_;
      const Vec3 rest = rig_->skin.mesh.vertices.row(v);
      brush_point_ = skin_.rows() > v ? Vec3(skin_.row(v)) : rest;
      brush_point_set_ = true;
      ImGui::Text("skin vertex %ld", v);
      ImGui::Text("fat %.4f m, tissue %.3g N/m per m^2", rig_->skin.fat[v], rig_->skin.tissue_stiffness[v]);
      ImGui::Text("%s", rig_->skin.pin_link[v] >= 0 ? "pinned" : "free");
      static float radius = 0.03f, amount = 0.003f, tissue = 1e5f;
      ImGui::SliderFloat("brush radius", &radius, 0.005f, 0.2f, "%.3f m");
      ImGui::SliderFloat("fat amount", &amount, 0.0005f, 0.02f, "%.4f m");
      auto stroke = [&](const char* cmd, const char* mode, double a) {
        command(json{{"cmd", cmd}, {"mode", mode}, {"centre", {rest.x(), rest.y(), rest.z()}}, {"radius", radius}, {"amount", a}});
      };
      if (ImGui::Button("Thicken fat")) stroke("paint_fat", "add", amount);
      ImGui::SameLine();
      if (ImGui::Button("Thin fat")) stroke("paint_fat", "subtract", amount);
      ImGui::SameLine();
      if (ImGui::Button("Smooth fat")) stroke("paint_fat", "smooth", 0.5);
      ImGui::SliderFloat("tissue amount", &tissue, 1e3f, 1e6f, "%.3g", ImGuiSliderFlags_Logarithmic);
      if (ImGui::Button("Stiffen tissue")) stroke("paint_tissue", "add", tissue);
      ImGui::SameLine();
      if (ImGui::Button("Soften tissue")) stroke("paint_tissue", "subtract", tissue);
    } else {
      ImGui::TextWrapped("Click a joint, a muscle or the skin to select it. Drag to orbit, right-drag to pan, "
                         "wheel to zoom. Ctrl+drag pulls the skin; Alt+drag moves the selected joint by inverse "
                         "kinematics; Shift+drag moves the selected joint or muscle. Space plays, K keys the posture, Ctrl+Z / Ctrl+Y undo and redo.");
    }
    ImGui::End();
  }

  void timeline(const model::Scene& s) {
    int w = 0, h = 0;
    window_.framebuffer_size(w, h);
    ImGui::SetNextWindowPos(ImVec2(316, float(h) - 120), ImGuiCond_FirstUseEver);
    ImGui::SetNextWindowSize(ImVec2(float(w) - 640, 112), ImGuiCond_FirstUseEver);
    ImGui::Begin("Timeline");
    if (ImGui::Button(playing_ ? "Pause" : "Play")) toggle_play();
    ImGui::SameLine();
    if (ImGui::Button("Key posture")) add_key();
    ImGui::SameLine();
    const double duration = std::max(s.animation.duration(), 1.0);
    float t = float(time_);
    ImGui::SetNextItemWidth(-1);
    if (ImGui::SliderFloat("##time", &t, 0.0f, float(duration), "%.2f s")) {
      time_ = t;
      use_animation_ = true;
    }
    std::string keys = "keys:";
    for (const auto& k : s.animation.keys) {
      char b[32];
      std::snprintf(b, sizeof b, " %.2f", k.time);
      keys += b;
    }
    ImGui::TextUnformatted(keys.c_str());
    if (!s.animation.keys.empty()) {
      double best = s.animation.keys[0].time;
      for (const auto& k : s.animation.keys)
        if (std::abs(k.time - time_) < std::abs(best - time_)) best = k.time;
      ImGui::SameLine();
      if (ImGui::Button("Remove nearest key")) command(json{{"cmd", "remove_key"}, {"time", best}});
      ImGui::SameLine();
      if (ImGui::Button("Move nearest key here") && std::abs(best - time_) > 1e-6)
        command(json{{"cmd", "move_key"}, {"from", best}, {"to", time_}});
    }
    ImGui::End();
  }

  void simulation(const model::Scene& s) {
    int w = 0, h = 0;
    window_.framebuffer_size(w, h);
    ImGui::SetNextWindowPos(ImVec2(float(w) - 316, 28), ImGuiCond_FirstUseEver);
    ImGui::SetNextWindowSize(ImVec2(308, 250), ImGuiCond_FirstUseEver);
    ImGui::Begin("Simulation");
    if (!rig_error_.empty()) ImGui::TextWrapped("no skin: %s", rig_error_.c_str());
    if (ImGui::Checkbox("simulate", &simulate_) && worker_) worker_->set_running(simulate_);
    ImGui::SameLine();
    if (ImGui::Button("Reset")) restart_sim();
    if (rig_) ImGui::Text("%ld skin vertices, %d pinned", long(rig_->skin.mesh.vertices.rows()), rig_->skin.pinned_count());
    ImGui::Text("steps %ld, last %.1f ms (%d iterations)", steps_, report_.ms, report_.iterations);
    ImGui::Text("display %.0f frames/s", ImGui::GetIO().Framerate);
    ImGui::Text("penetration %.2f mm, fat short by %.2f mm", 1e3 * report_.max_penetration, 1e3 * report_.max_fat_violation);
    ImGui::Text("contacts %d%s", report_.contacts, report_.finite ? "" : "  NON-FINITE (undone)");
    float friction = float(s.simulation.friction), damping = float(s.simulation.damping);
    ImGui::SliderFloat("friction", &friction, 0.0f, 1.0f);
    if (ImGui::IsItemDeactivatedAfterEdit()) command(json{{"cmd", "set_sim"}, {"friction", friction}});
    ImGui::SliderFloat("damping", &damping, 0.0f, 20.0f, "%.2f /s");
    if (ImGui::IsItemDeactivatedAfterEdit()) command(json{{"cmd", "set_sim"}, {"damping", damping}});
    if (ImGui::Button("Generate skin")) command(json{{"cmd", "set_skin"}, {"source", "generate"}});
    ImGui::SameLine();
    if (ImGui::Button("Refine skin x2")) start_long(json{{"cmd", "refine"}, {"factor", 2}}.dump(), "refining the skin");
    // A skin made elsewhere: an OBJ or PLY beside the scene (or on LEMAN_ASSET_PATH).
    ImGui::Text("skin: %s%s%s", s.skin.source.c_str(), s.skin.mesh.empty() ? "" : " ", s.skin.mesh.c_str());
    static char mesh_path[256] = "";
    ImGui::SetNextItemWidth(170);
    ImGui::InputText("##skinmesh", mesh_path, sizeof mesh_path);
    ImGui::SameLine();
    if (ImGui::Button("Use mesh skin"))
      command(json{{"cmd", "set_skin"}, {"source", "mesh"}, {"mesh", std::string(mesh_path)}});
    ImGui::End();
  }

  void messages() {
    int w = 0, h = 0;
    window_.framebuffer_size(w, h);
    ImGui::SetNextWindowPos(ImVec2(float(w) - 316, float(h) - 200), ImGuiCond_FirstUseEver);
    ImGui::SetNextWindowSize(ImVec2(308, 192), ImGuiCond_FirstUseEver);
    ImGui::Begin("Messages");
    for (const auto& m : messages_) ImGui::TextWrapped("%s", m.c_str());
    if (ImGui::GetScrollY() >= ImGui::GetScrollMaxY()) ImGui::SetScrollHereY(1.0f);
    ImGui::End();
  }

  void path_popup(bool& open_flag, const char* title, const char* button, char* buf, size_t size,
                  const std::function<void(const std::string&)>& action) {
    if (open_flag) {
      ImGui::OpenPopup(title);
      open_flag = false;
    }
    if (ImGui::BeginPopupModal(title, nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
      if (ImGui::IsWindowAppearing()) ImGui::SetKeyboardFocusHere();
      const bool enter = ImGui::InputText("path", buf, size, ImGuiInputTextFlags_EnterReturnsTrue);
      if (ImGui::Button(button) || enter) {
        action(buf);
        ImGui::CloseCurrentPopup();
      }
      ImGui::SameLine();
      if (ImGui::Button("Cancel")) ImGui::CloseCurrentPopup();
      ImGui::EndPopup();
    }
  }

  void popups() {
    static char open_buf[512] = "", export_buf[512] = "export";
    path_popup(open_open_, "Open", "Open", open_buf, sizeof open_buf, [this](const std::string& p) {
      if (version_ != saved_version_) log("note: the unsaved changes stay in " + recovery_);
      if (version_ != saved_version_) autosave();
      open(p);
    });
    path_popup(export_open_, "Export glTF", "Bake and export", export_buf, sizeof export_buf,
               [this](const std::string& p) { export_glb(p); });
    if (!open_request_.empty()) {
      const std::string p = open_request_;
      open_request_.clear();
      if (version_ != saved_version_) autosave();
      open(p);
    }
    if (busy()) {
      ImGui::OpenPopup("Working");
      if (ImGui::BeginPopupModal("Working", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
        ImGui::Text("%s", long_what_.c_str());
        ImGui::ProgressBar(float(long_progress_.load()), ImVec2(300, 0));
        if (ImGui::Button("Cancel")) long_cancel_ = true;
        ImGui::EndPopup();
      }
    }
    if (save_as_open_) {
      ImGui::OpenPopup("Save as");
      save_as_open_ = false;
    }
    if (ImGui::BeginPopupModal("Save as", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
      static char buf[512] = "";
      if (buf[0] == 0) std::snprintf(buf, sizeof buf, "%s", path_.empty() ? "untitled.json" : path_.c_str());
      ImGui::InputText("file", buf, sizeof buf);
      if (ImGui::Button("Save")) {
        save(buf);
        ImGui::CloseCurrentPopup();
      }
      ImGui::SameLine();
      if (ImGui::Button("Cancel")) ImGui::CloseCurrentPopup();
      ImGui::EndPopup();
    }
    if (offer_recovery_) {
      ImGui::OpenPopup("Recover");
      offer_recovery_ = false;
    }
    if (ImGui::BeginPopupModal("Recover", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
      ImGui::Text("Unsaved changes from an earlier session were kept in\n%s", recovery_.c_str());
      ImGui::TextDisabled("Enter recovers, Escape discards");
      const bool enter = ImGui::IsKeyPressed(ImGui::GetKeyIndex(ImGuiKey_Enter), false);
      const bool escape = ImGui::IsKeyPressed(ImGui::GetKeyIndex(ImGuiKey_Escape), false);
      if (ImGui::Button("Recover") || enter) {
        try {
          model::Scene r = model::load_scene(recovery_);
          if (!path_.empty()) r.directory = parent_dir(path_);
          doc_ = model::Document(std::move(r));
          ++version_;
          rebuild();
          log("recovered " + recovery_);
        } catch (const Error& e) {
          log(std::string("error: ") + e.what());
        }
        ImGui::CloseCurrentPopup();
      }
      ImGui::SameLine();
      if (ImGui::Button("Discard") || escape) {
        std::remove(recovery_.c_str());
        ImGui::CloseCurrentPopup();
      }
      ImGui::EndPopup();
    }
    if (quit_requested_) {
      quit_requested_ = false;
      if (version_ == saved_version_) window_.request_close();
      else ImGui::OpenPopup("Unsaved changes");
    }
    if (ImGui::BeginPopupModal("Unsaved changes", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
      ImGui::Text("Save the changes before quitting?");
      if (ImGui::Button("Save")) {
        save(path_.empty() ? std::string("untitled.json") : path_);
        window_.request_close();
      }
      ImGui::SameLine();
      if (ImGui::Button("Discard")) {
        saved_version_ = version_;  // nothing to recover
        window_.request_close();
      }
      ImGui::SameLine();
      if (ImGui::Button("Cancel")) ImGui::CloseCurrentPopup();
      ImGui::EndPopup();
    }
  }

  enum class DragMode { none, orbit, pan, pull, ik, move, handle };

  ViewOptions opt_;
  ui::Window window_;
  model::Document doc_;
  std::string path_, recovery_;
  std::unique_ptr<ui::Renderer> renderer_;
  std::unique_ptr<model::Rig> rig_;
  std::string rig_error_;
  model::Scene rig_scene_;
  model::SimSettings sim_settings_;
  std::unique_ptr<SimWorker> worker_;
  std::unique_ptr<mesh::Picker> picker_;
  int skin_pick_ = -1;
  std::vector<int> muscle_pick_;
  std::vector<ui::DrawMesh> muscle_local_;  // muscle meshes in their own frames
  std::vector<Positions> muscle_world_;     // placed for the current frame (update())
  Positions skin_;
  model::StepReport report_;
  long steps_ = 0;
  ui::Camera camera_;
  ui::InputState input_;
  double wheel_ = 0;
  bool dragging_ = false;
  DragMode drag_mode_ = DragMode::none;
  double press_x_ = 0, press_y_ = 0, pull_depth_ = 0;
  long pull_vertex_ = -1;
  bool ik_active_ = false;
  Vec3 move_start_ = Vec3::Zero(), move_delta_ = Vec3::Zero();  // world, Shift-drag of a selection
  ui::Handle handle_ = ui::Handle::none;  // the rotate / scale handle being dragged
  ui::Gizmo handle_gizmo_;                // the handles as they were at the press
  ui::Pixel handle_press_ = ui::Pixel::Zero();
  ui::GizmoDrag handle_drag_;
  model::Pose handle_pose_;               // the posture when a joint's ring was grabbed
  model::Pose ik_pose_;
  Selection selection_ = Selection::none;
  int selected_joint_ = -1, selected_muscle_ = -1;
  long selected_vertex_ = 0;
  Vec3 brush_point_ = Vec3::Zero();
  bool brush_point_set_ = false;
  double time_ = 0;
  bool playing_ = false, use_animation_ = false, simulate_ = true;
  bool show_skin_ = true, show_muscles_ = true, show_bones_ = true, wireframe_ = false;
  float skin_alpha_ = 0.55f, muscle_alpha_ = 1.0f;
  bool show_anchors_ = false, show_fat_ = false;
  json deferred_;  // a command a panel asked for, run once the panels are drawn
  bool save_as_open_ = false, offer_recovery_ = false, quit_requested_ = false;
  bool open_open_ = false, export_open_ = false;
  std::string open_request_;
  long version_ = 0, saved_version_ = 0, autosaved_version_ = 0;
  std::vector<std::string> messages_;
  std::vector<ScriptStep> script_;
  size_t next_step_ = 0;
  int wait_frames_ = 0;
  std::string pending_screenshot_;
  std::unique_ptr<Listener> listener_;
  bool errors_in_script_ = false;
  std::ofstream record_;
  long frame_ = 0, recorded_frame_ = 0;
  std::thread long_thread_;
  std::unique_ptr<model::Document> long_doc_;
  std::atomic<bool> long_cancel_{false}, long_done_{false};
  bool long_changes_doc_ = true;
  std::atomic<double> long_progress_{0};
  std::mutex long_mutex_;
  std::string long_error_, long_what_;
};

}  // namespace

int run_viewer(const ViewOptions& opt) {
  Viewer v(opt);
  return v.run();
}

}  // namespace leman::app
