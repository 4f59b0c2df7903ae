#include "app/viewer/session.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <sstream>

#include "core/error.h"
#include "core/files.h"
#include "document/bake.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "formats/gltf.h"

namespace leman::app {
namespace {

bool file_exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

double mtime(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 ? double(st.st_mtime) : 0.0;
}

bool newer_recovery(const std::string& recovery, const std::string& path) {
  return file_exists(recovery) && mtime(recovery) >= mtime(path);
}

model::Scene empty_scene() {
  return model::parse_scene(R"({"leman_scene": 1, "name": "untitled", "skeleton": {"joints": [{"name": "root", "parent": null}]}})",
                            "new scene", ".");
}

// Where a new scene's unsaved changes go: the user's own state folder
// ($XDG_STATE_HOME/leman, else ~/.local/state/leman, made if missing), never a folder other
// users or other sessions' HOME share.
std::string untitled_recovery() {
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

std::string recent_file() {
  const char* home = std::getenv("HOME");
  return home ? std::string(home) + "/.config/leman/recent" : std::string();
}

}  // namespace

Session::Session(const std::string& path)
    : doc_(path.empty() ? empty_scene() : model::load_scene(path)), path_(path) {
  recovery_ = path_.empty() ? untitled_recovery() : path_ + ".recovery.json";
  recovery_offered_ = newer_recovery(recovery_, path_);
  if (!path_.empty()) remember(path_);
}

Session::~Session() { stop_job(); }

std::string Session::try_command(const std::string& json_text, const std::string& origin) {
  std::string error;
  if (busy()) {
    error = origin + ": wait for " + job_what_ + " to finish (or cancel it)";
  } else {
    try {
      doc_.apply(json_text, origin);
      changed();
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

bool Session::command(const std::string& json_text, const std::string& origin) {
  const bool ok = try_command(json_text, origin).empty();
  if (!ok) ++failed_;
  return ok;
}

void Session::history(bool forward) {
  if (busy() || !(forward ? doc_.redo() : doc_.undo())) return;
  changed();
  log(forward ? "redo" : "undo");
}

void Session::changed() {
  ++version_;
  if (on_change) on_change();
}

std::string Session::save(const std::string& path) {
  try {
    model::save_scene(path, doc_.scene());
    path_ = path;
    saved_version_ = version_;
    model::remove_saved_scene(recovery_);
    recovery_ = path_ + ".recovery.json";
    remember(path_);
    log("saved " + path);
    return "";
  } catch (const Error& e) {
    log(std::string("error: ") + e.what());
    return e.what();
  }
}

bool Session::open(const std::string& path) {
  if (busy()) return false;
  try {
    model::Scene s = model::load_scene(path);
    doc_ = model::Document(std::move(s));
    path_ = path;
    recovery_ = path_ + ".recovery.json";
    ++version_;
    saved_version_ = version_;
    remember(path_);
    if (newer_recovery(recovery_, path_)) recovery_offered_ = true;
    return true;
  } catch (const Error& e) {
    log(std::string("error: ") + e.what());  // the document stays as it was
    return false;
  }
}

bool Session::recover() {
  try {
    model::Scene r = model::load_scene(recovery_);
    if (!path_.empty()) r.directory = parent_dir(path_);
    doc_ = model::Document(std::move(r));
    ++version_;
    return true;
  } catch (const Error& e) {
    log(std::string("error: ") + e.what());
    return false;
  }
}

void Session::discard_recovery() { model::remove_saved_scene(recovery_); }

void Session::autosave() {
  try {
    model::save_scene(recovery_, doc_.scene());
    autosaved_version_ = version_;
  } catch (const Error& e) {
    log(std::string("autosave failed: ") + e.what());
  }
}

void Session::autosave_every(double now, double seconds) {
  if (last_autosave_ < 0) last_autosave_ = now;
  if (version_ != autosaved_version_ && now - last_autosave_ > seconds) {
    autosave();
    last_autosave_ = now;
  }
}

void Session::close() {
  if (version_ == saved_version_) model::remove_saved_scene(recovery_);
}

std::vector<std::string> Session::recent() {
  std::vector<std::string> out;
  const std::string f = recent_file();
  if (f.empty() || !file_exists(f)) return out;
  std::istringstream in(read_file(f));
  std::string line;
  while (std::getline(in, line) && out.size() < 8)
    if (!line.empty()) out.push_back(line);
  return out;
}

void Session::remember(const std::string& path) {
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

void Session::start_job(const std::string& what, bool changes_doc, std::function<void(const ProgressFn&)> job) {
  if (job_thread_.joinable()) return;
  job_changes_doc_ = changes_doc;
  job_cancel_ = false;
  job_done_ = false;
  job_progress_ = 0;
  job_what_ = what;
  job_doc_ = std::make_unique<model::Document>(doc_);
  job_thread_ = std::thread([this, job = std::move(job)] {
    const ProgressFn progress = [this](double f, const std::string&) {
      job_progress_ = f;
      return !job_cancel_.load();
    };
    try {
      job(progress);
    } catch (const Error& e) {
      std::lock_guard<std::mutex> lock(job_mutex_);
      job_error_ = e.what();
    } catch (const Cancelled&) {
      std::lock_guard<std::mutex> lock(job_mutex_);
      job_error_ = "cancelled";
    }
    job_done_ = true;
  });
}

void Session::start_command_job(const std::string& json_text, const std::string& what) {
  start_job(what, true, [this, json_text](const ProgressFn& progress) {
    job_doc_->progress = progress;
    job_doc_->apply(json_text, "view");
  });
}

void Session::export_glb(const std::string& dir) {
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

void Session::finish_job() {
  if (!job_thread_.joinable() || !job_done_) return;
  job_thread_.join();
  std::string error;
  {
    std::lock_guard<std::mutex> lock(job_mutex_);
    error.swap(job_error_);
  }
  if (error.empty() && job_changes_doc_) {
    job_doc_->progress = {};
    doc_ = std::move(*job_doc_);
    changed();
    log(job_what_ + ": done");
  } else if (error.empty()) {
    log(job_what_ + ": done");
  } else {
    log(job_what_ + ": " + error);
  }
  job_doc_.reset();
}

void Session::stop_job() {
  if (!job_thread_.joinable()) return;
  job_cancel_ = true;
  job_thread_.join();
}

void Session::log(const std::string& line) {
  messages_.push_back(line);
  if (messages_.size() > 200) messages_.erase(messages_.begin());
  std::fprintf(stderr, "leman view: %s\n", line.c_str());
}

}  // namespace leman::app
