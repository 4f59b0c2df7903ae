// The modeler's session: the document with its undo history, its file, autosave and recovery,
// the recent files, the background jobs (refine, bake and export) and the message log.
#pragma once
#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/progress.h"
#include "document/commands.h"

namespace leman::app {

class Session {
 public:
  /// Opens `path` (empty: a new scene with one root joint). Throws Error when it cannot be read.
  explicit Session(const std::string& path);
  ~Session();  ///< cancels and joins a running job
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  const model::Document& doc() const { return doc_; }
  const model::Scene& scene() const { return doc_.scene(); }
  const std::string& path() const { return path_; }
  const std::string& recovery() const { return recovery_; }
  bool unsaved() const { return version_ != saved_version_; }

  /// Called after every change of the document (a command, undo, redo, a job's result, a
  /// recovery), so the window can rebuild what depends on it.
  std::function<void()> on_change;

  /// Applies a command; "" on success, else the error (also logged).
  std::string try_command(const std::string& json_text, const std::string& origin);
  /// The same; counts the failures (failed_commands()).
  bool command(const std::string& json_text, const std::string& origin);
  int failed_commands() const { return failed_; }
  void undo() { history(false); }
  void redo() { history(true); }

  /// Saves the document to `path`; "" on success, else the error (also logged).
  std::string save(const std::string& path);
  /// Saves to the document's own file (untitled.json for a new scene).
  std::string save() { return save(path_.empty() ? std::string("untitled.json") : path_); }
  /// Replaces the document by the scene at `path`; false (logged) when it cannot be read, and the
  /// document stays as it was.
  bool open(const std::string& path);
  /// Replaces the document by the recovery file's scene; false (logged) when it cannot be read.
  bool recover();
  /// Drops the recovery file (the user discarded it).
  void discard_recovery();
  /// Writes the unsaved changes to the recovery file; a failure is logged.
  void autosave();
  /// Autosaves when there are changes since the last autosave and `seconds` have passed.
  void autosave_every(double now, double seconds);
  /// Treats the current document as saved (the user discarded the changes).
  void forget_changes() { saved_version_ = version_; }
  /// True once after a recovery file newer than the document's file was found (when the session
  /// started or a scene was opened): the window then offers it.
  bool take_recovery_offer() {
    const bool offered = recovery_offered_;
    recovery_offered_ = false;
    return offered;
  }
  /// At exit: the recovery file goes when there is nothing unsaved.
  void close();

  /// Recent files: $HOME/.config/leman/recent (one path per line, newest first, at most 8).
  static std::vector<std::string> recent();

  // --- background jobs ----------------------------------------------------------------------
  /// Runs `job` on a thread with progress and cancel. With `changes_doc` the job edits a copy of
  /// the document (job_doc()) and the copy replaces the document when it succeeds.
  void start_job(const std::string& what, bool changes_doc, std::function<void(const ProgressFn&)> job);
  /// A long command (refine) as a job on a copy of the document.
  void start_command_job(const std::string& json_text, const std::string& what);
  /// Bakes the animation into `dir` and exports it as skin.glb, as a job.
  void export_glb(const std::string& dir);
  /// Takes the result of a finished job (call once per frame).
  void finish_job();
  /// Cancels a running job and waits for it.
  void stop_job();
  bool busy() const { return job_thread_.joinable(); }
  const std::string& job_what() const { return job_what_; }
  double job_progress() const { return job_progress_.load(); }
  void cancel_job() { job_cancel_ = true; }

  void log(const std::string& line);
  const std::vector<std::string>& messages() const { return messages_; }

 private:
  void history(bool forward);
  void changed();
  static void remember(const std::string& path);

  model::Document doc_;
  std::string path_, recovery_;
  long version_ = 0, saved_version_ = 0, autosaved_version_ = 0;
  double last_autosave_ = -1;
  bool recovery_offered_ = false;
  int failed_ = 0;
  std::vector<std::string> messages_;
  std::thread job_thread_;
  std::unique_ptr<model::Document> job_doc_;
  std::atomic<bool> job_cancel_{false}, job_done_{false};
  bool job_changes_doc_ = true;
  std::atomic<double> job_progress_{0};
  std::mutex job_mutex_;
  std::string job_error_, job_what_;
};

}  // namespace leman::app
