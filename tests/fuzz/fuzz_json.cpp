// libFuzzer target: the one JSON reader (model::parse_json) every JSON input goes through. It may
// only refuse with LEMAN's error; what it accepts is at most kMaxJsonDepth deep, prints without
// throwing (bad UTF-8 cannot get in) and parses back to the same document.
#include <algorithm>

#include "document/json_node.h"
#include "fuzz_input.h"
#include "json_mutator.h"

LEMAN_FUZZ_JSON_MUTATOR

namespace {

int depth(const leman::model::json& j) {
  int d = 0;
  if (j.is_array() || j.is_object())
    for (const auto& e : j) d = std::max(d, depth(e));  // bounded: the reader refused deeper ones
  return d + (j.is_array() || j.is_object() ? 1 : 0);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace leman;
  const std::string text = fuzz::text(data, size);
  model::json j;
  try {
    j = model::parse_json(text, "fuzz.json");
  } catch (const Error& e) {
    fuzz::require(std::string(e.what()).size() < 1000, "a reader error is longer than 1000 bytes");
    return 0;
  }
  fuzz::require(depth(j) <= model::kMaxJsonDepth, "a parsed document is deeper than the limit");
  const std::string dumped = j.dump();  // throws on bad UTF-8: a finding
  fuzz::require(model::parse_json(dumped, "fuzz.json (dumped)") == j, "a document does not survive dump and parse");
  fuzz::require(model::json_excerpt(j).size() <= leman::kExcerptBytes + 8, "an excerpt is too long");
  return 0;
}
