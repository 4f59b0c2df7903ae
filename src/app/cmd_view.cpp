// `leman view`: the interactive modeler's options.
#include <iostream>

#include "app/args.h"
#include "app/subcommands.h"
#include "app/viewer/viewer.h"

namespace leman::app {

int cmd_view(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"script", "record", "screenshot", "size", "autosave", "listen", "listen-idle"}, {"help", "exit"});
  if (a.has("help")) {
    std::cout << "leman view [SCENE] [--script EVENTS] [--record EVENTS] [--screenshot PNG] [--exit]\n"
                 "           [--size WxH] [--autosave SECONDS] [--listen SOCKET] [--listen-idle SECONDS]\n"
                 "  The interactive modeler (needs a display; headless: xvfb-run). Without SCENE it\n"
                 "  starts a new scene with one root joint. --script replays an event file (mouse,\n"
                 "  keys, commands, waits, screenshots; docs/viewer.md) through the window's input\n"
                 "  path; --exit quits when it ends; --screenshot saves the last frame; --record\n"
                 "  writes this session's input as an event file. Unsaved changes are kept in\n"
                 "  SCENE.recovery.json every SECONDS (default 30); the next start offers them.\n"
                 "  --listen takes messages (commands, events, queries; one JSON object per line,\n"
                 "  answered by one) from other processes on the Unix socket SOCKET; a connection\n"
                 "  silent for --listen-idle SECONDS (default 300) is closed.\n";
    return 0;
  }
  if (a.pos.size() > 1) throw Usage("view takes at most one SCENE file");
  ViewOptions opt;
  if (!a.pos.empty()) opt.scene = a.pos[0];
  if (a.has("script")) opt.script = a.get("script");
  const std::vector<std::string> inputs = {opt.scene, opt.script};
  if (a.has("record")) opt.record = output_path(a, "record", inputs);
  if (a.has("screenshot")) opt.screenshot = output_path(a, "screenshot", inputs);
  if (a.has("listen")) opt.listen = a.get("listen");
  opt.exit_after_script = a.has("exit");
  if (opt.exit_after_script && opt.script.empty()) throw Usage("--exit needs --script");
  if (a.has("listen-idle")) {
    if (!a.has("listen")) throw Usage("--listen-idle needs --listen");
    opt.listen_idle_seconds = parse_number(a.get("listen-idle"), "--listen-idle");
    if (!(opt.listen_idle_seconds >= 0.1 && opt.listen_idle_seconds <= 86400))
      throw Usage("--listen-idle must be within [0.1, 86400] seconds");
  }
  parse_size(a, opt.width, opt.height, 320, 240, "1280x720");
  if (a.has("autosave")) {
    opt.autosave_seconds = parse_number(a.get("autosave"), "--autosave");
    if (!(opt.autosave_seconds >= 0.1 && opt.autosave_seconds <= 3600))
      throw Usage("--autosave must be within [0.1, 3600] seconds");
  }
  return run_viewer(opt);
}

}  // namespace leman::app
