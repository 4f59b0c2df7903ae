// The command layer: the document (a Scene) changes only through commands, one JSON object each,
// from scripts, the viewer or another process. Every command is undoable.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "core/progress.h"
#include "model/scene.h"

namespace leman::model {

/// A bake asked for by a command: output folder and optional overrides (0 = scene default).
struct BakeRequest {
  std::string out_dir;
  double fps = 0;
  int frames = 0;
};

class Document {
 public:
  explicit Document(Scene scene) : scene_(std::move(scene)) {}

  const Scene& scene() const { return scene_; }

  /// Applies one command (JSON object text). `origin` (e.g. "script.txt:3") prefixes errors.
  /// Throws Error naming the origin and the problem; the document is then unchanged.
  void apply(const std::string& command_json, const std::string& origin);

  bool can_undo() const { return !undo_.empty(); }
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

 private:
  void commit(Scene next);
  Scene scene_;
  std::vector<Scene> undo_, redo_;
};

/// Applies a script: one JSON command per line; blank lines and lines starting with '#' are
/// skipped. The whole script is validated on a copy first (bakes are not run), so an invalid
/// line (reported as "<name>:<line>: ...") leaves the document unchanged and writes nothing.
void run_script(Document& doc, const std::string& text, const std::string& name);

}  // namespace leman::model
