// libFuzzer target: command scripts (model::run_script) on the default arm. A script that fails
// leaves the document as it was; one that succeeds can be undone back to it.
#include "fuzz_input.h"
#include "json_mutator.h"
#include "core/progress.h"
#include "document/commands.h"
#include "document/scene_io.h"

LEMAN_FUZZ_JSON_MUTATOR

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  static const model::Scene arm = model::load_scene(LEMAN_SOURCE_DIR "/data/characters/arm.json");
  model::Document doc(arm);
  doc.progress = [](double, const std::string&) { return false; };  // long commands (refine) cancel at once
  try {
    model::run_script(doc, fuzz::text(data, size), "fuzz.txt");
  } catch (const Error&) {
    fuzz::require(doc.scene() == arm, "a failed script changed the document");
    return 0;
  } catch (const Cancelled&) {
    fuzz::require(doc.scene() == arm, "a cancelled script changed the document");
    return 0;
  }
  while (doc.undo()) {
  }
  // (A script of more steps than the history keeps cannot be undone to its start.)
  if (doc.dropped_steps() == 0) fuzz::require(doc.scene() == arm, "undoing a whole script does not restore the document");
  return 0;
}
