// libFuzzer target: scene files (model::parse_scene). A scene that parses must save and parse
// back to the same scene.
#include "fuzz_input.h"
#include "json_mutator.h"
#include "document/scene_io.h"

LEMAN_FUZZ_JSON_MUTATOR

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  const std::string dir = LEMAN_SOURCE_DIR "/data/characters";
  fuzz::expect_clean([&] {
    const model::Scene s = model::parse_scene(fuzz::text(data, size), "fuzz.json", dir);
    const model::Scene back = model::parse_scene(model::scene_to_json(s), "fuzz.json (saved)", dir);
    fuzz::require(back == s, "a parsed scene does not survive save and load");
  });
  return 0;
}
