// libFuzzer target: the plain model data the sandboxed assimp reader hands back over its pipe
// (model::parse_model_bytes, checked against a budget), and what import-model makes of it next
// (model::rig_from_model: the skeleton by the bind pose, the weights, the animation as keys).
// Properties: whatever parses writes back to bytes that parse to the same bytes again.
#include "formats/model_file.h"
#include "formats/model_rig.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  model::ModelBudget budget;  // small, so a count in the input cannot make the run slow
  budget.nodes = 2000;
  budget.vertices = 20000;
  budget.triangles = 40000;
  budget.weights = 80000;
  budget.keys = 20000;
  budget.name_bytes = 256;
  model::ModelFile file;
  try {
    file = model::parse_model_bytes(fuzz::text(data, size), "fuzz.model", budget);
  } catch (const Error&) {
    return 0;
  }
  const std::string again = model::model_bytes(file);
  std::string twice;
  try {
    twice = model::model_bytes(model::parse_model_bytes(again, "again.model", budget));
  } catch (const Error&) {
    fuzz::require(false, "model bytes written from a parsed model do not parse");
  }
  fuzz::require(twice == again, "model bytes do not round-trip");
  for (int animation = -1; animation < int(std::min<size_t>(file.animations.size(), 2)); ++animation)
    fuzz::expect_clean([&] { model::rig_from_model(file, {1.0, animation, 30}); });
  return 0;
}
