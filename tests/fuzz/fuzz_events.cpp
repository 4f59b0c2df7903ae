// libFuzzer target: the modeler's event files (app::parse_events); a parsed event prints back.
#include "app/viewer/events.h"
#include "fuzz_input.h"
#include "json_mutator.h"

LEMAN_FUZZ_JSON_MUTATOR

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  fuzz::expect_clean([&] {
    for (const app::ScriptStep& s : app::parse_events(fuzz::text(data, size), "fuzz.events"))
      if (s.kind == app::ScriptStep::Kind::input) app::event_json(s.input);
  });
  return 0;
}
