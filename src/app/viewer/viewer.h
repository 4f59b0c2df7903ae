// app/viewer/: the modeler, in small parts (session, stage, tools, panels, event player, socket);
// uses document, formats and ui, and ImGui for its panels' widgets.
// `leman view`: the interactive modeler. A window with the character (skin simulating live over
// the muscles and bones), panels for every layer, and input - real or replayed from an event
// file - that ends up as commands on the document, so everything is undoable.
#pragma once
#include <string>

namespace leman::app {

struct ViewOptions {
  std::string scene;       ///< empty: a new scene with one root joint
  std::string script;      ///< event file to replay (one JSON object per line)
  std::string record;      ///< write the session's input events here
  std::string screenshot;  ///< PNG of the last frame
  bool exit_after_script = false;
  double autosave_seconds = 30;  ///< unsaved changes go to <scene>.recovery.json this often
  std::string listen;      ///< Unix socket path for messages from other processes (docs/viewer.md)
  double listen_idle_seconds = 300;  ///< a silent connection to the socket is closed after this
  int width = 1280, height = 720;
};

/// Runs the modeler until the window closes (or the script ends, with exit_after_script).
/// Returns the process exit code; throws Error when the window cannot open or an input file is bad.
int run_viewer(const ViewOptions& options);

}  // namespace leman::app
