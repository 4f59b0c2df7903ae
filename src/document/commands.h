// The command layer: the document (a Scene) changes only through commands, one JSON object each,
// from scripts, the viewer or another process. Every command is undoable.
#pragma once
#include <deque>
#include <functional>
#include <string>
#include <vector>

#include "core/progress.h"
#include "document/scene.h"

namespace leman::model {

/// A bake asked for by a command: output folder and optional overrides (0 = scene default).
struct BakeRequest {
  std::string out_dir;
  double fps = 0;
  int frames = 0;
};

/// Undo steps kept at most; the history is also kept within a quarter of the memory budget
/// (core/memory.h), the oldest steps dropped first.
constexpr size_t kMaxUndoSteps = 1000;

class Document {
 public:
  explicit Document(Scene scene) : scene_(std::move(scene)) {}

  const Scene& scene() const { return scene_; }

  /// Applies one command (JSON object text). `origin` (e.g. "script.txt:3") prefixes errors.
  /// Throws Error naming the origin and the problem; the document is then unchanged.
  void apply(const std::string& command_json, const std::string& origin);

  bool can_undo() const { return !undo_.empty(); }
  /// Steps that can be undone now (the history is bounded: see kMaxUndoSteps).
  size_t undo_steps() const { return undo_.size(); }
  /// Steps dropped from the start of the history to keep it within its bounds.
  size_t dropped_steps() const { return dropped_; }
  bool can_redo() const { return !redo_.empty(); }
  /// Undo / redo the last command; false when there is nothing to undo / redo.
  bool undo();
  bool redo();

  /// Called by the "bake" command with the document as it is then. When unset, a bake command
  /// is validated but does nothing (a dry run).
  std::function<void(const Scene&, const BakeRequest&)> on_bake;

  /// Progress of long commands (refine); returning false cancels the command (Cancelled is
  /// thrown, the document is unchanged).
  ProgressFn progress;

  /// Takes the scene and the undo / redo history of `done`, a document that started from this
  /// one's scene (the copy run_script validates on), as if its commands had run here.
  void absorb(Document&& done);

 private:
  struct Step {
    Scene scene;
    double bytes;  // what it holds that the scene after it does not share (scene_bytes)
  };
  void commit(Scene next);
  void trim_history();
  Scene scene_;
  std::deque<Step> undo_, redo_;
  double undo_bytes_ = 0;
  size_t dropped_ = 0;
};

/// Applies a script: one JSON command per line; blank lines and lines starting with '#' are
/// skipped. The whole script runs on a copy first (with the document's progress, so it can be
/// cancelled; bakes are only recorded), so an invalid line (reported as "<name>:<line>: ...")
/// leaves the document unchanged and writes nothing. Then the document takes the copy's result
/// and history, and the bakes run in order, each on the scene as it was at its line.
void run_script(Document& doc, const std::string& text, const std::string& name);

}  // namespace leman::model
