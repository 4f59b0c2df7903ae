#include "app/viewer/panels/panels.h"

namespace leman::app {

void draw_panels(Context& c) {
  main_menu(c);
  outliner(c);
  properties(c);
  timeline(c);
  simulation_panel(c);
  messages(c);
  popups(c);
}

}  // namespace leman::app
