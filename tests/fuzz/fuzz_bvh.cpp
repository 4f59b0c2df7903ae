// libFuzzer target: BVH motion capture (model::parse_bvh) and retarget maps, with a mutator
// that builds deep and wide hierarchies (bvh_mutator.h).
#include "bvh_mutator.h"
#include "fuzz_input.h"
#include "formats/bvh.h"

LEMAN_FUZZ_BVH_MUTATOR

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  const std::string text = fuzz::text(data, size);
  fuzz::expect_clean([&] { model::parse_bvh(text, "fuzz.bvh"); });
  fuzz::expect_clean([&] { model::parse_retarget_map(text, "fuzz.map.json"); });
  return 0;
}
