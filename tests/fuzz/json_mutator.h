// A structure-aware mutator for the JSON targets (libFuzzer's LLVMFuzzerCustomMutator): most
// mutations are libFuzzer's own, the rest reshape the document as an attacker would - a value
// wrapped in hundreds of levels of arrays or objects, an element repeated thousands of times,
// a number past a double's range or a coordinate past any character's, bytes that are not UTF-8,
// a long token. Byte-level mutation rarely builds these: a deep nesting needs its brackets
// balanced, a wide one its commas.
#pragma once
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>

extern "C" size_t LLVMFuzzerMutate(uint8_t* data, size_t size, size_t max_size);

namespace leman::fuzz {

// A span [a, b) of `s` that starts at a bracket and ends at its match (outside strings), or
// the whole text when none is found.
inline void balanced_span(const std::string& s, std::mt19937& rng, size_t& a, size_t& b) {
  a = 0;
  b = s.size();
  if (s.empty()) return;
  for (int attempt = 0; attempt < 8; ++attempt) {
    const size_t start = rng() % s.size();
    if (s[start] != '[' && s[start] != '{') continue;
    int depth = 0;
    bool in_string = false;
    for (size_t i = start; i < s.size(); ++i) {
      const char c = s[i];
      if (in_string) {
        if (c == '\\') ++i;
        else if (c == '"') in_string = false;
        continue;
      }
      if (c == '"') in_string = true;
      else if (c == '[' || c == '{') ++depth;
      else if ((c == ']' || c == '}') && --depth == 0) {
        a = start;
        b = i + 1;
        return;
      }
    }
  }
}

inline size_t mutate_json(uint8_t* data, size_t size, size_t max_size, unsigned seed) {
  std::mt19937 rng(seed);
  if (rng() % 4 != 0) return LLVMFuzzerMutate(data, size, max_size);
  std::string s(reinterpret_cast<const char*>(data), size);
  size_t a = 0, b = 0;
  balanced_span(s, rng, a, b);
  const std::string value = s.substr(a, b - a);
  std::string out;
  switch (rng() % 6) {
    case 0: {  // deep: the value inside many arrays or single-key objects
      const size_t n = 1 + rng() % 4000;
      const bool arrays = rng() % 2;
      std::string open, close;
      for (size_t i = 0; i < n; ++i) {
        open += arrays ? "[" : "{\"a\":";
        close += arrays ? "]" : "}";
      }
      out = s.substr(0, a) + open + value + close + s.substr(b);
      break;
    }
    case 1: {  // wide: the value repeated
      const size_t n = 2 + rng() % 5000;
      std::string many = "[";
      for (size_t i = 0; i < n && many.size() < max_size; ++i) many += (i ? "," : "") + value;
      out = s.substr(0, a) + many + "]" + s.substr(b);
      break;
    }
    case 2: {  // numbers at and past the edges
      static const char* const numbers[] = {"1e308", "-1e308", "1e309", "1e-300", "4e-324", "1e9", "1e10", "-0",
                                            "9007199254740993", "18446744073709551616", "1e7", "NaN", "Infinity"};
      const size_t at = size ? rng() % size : 0;
      out = s.substr(0, at) + numbers[rng() % (sizeof numbers / sizeof *numbers)] + s.substr(at);
      break;
    }
    case 3: {  // bytes that are not UTF-8, inside a string or anywhere
      static const char* const bytes[] = {"\xff", "\xc0\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80", "\xc3", "\xe2\x82"};
      const size_t at = size ? rng() % size : 0;
      out = s.substr(0, at) + bytes[rng() % (sizeof bytes / sizeof *bytes)] + s.substr(at);
      break;
    }
    case 4: {  // a long token
      const size_t at = size ? rng() % size : 0;
      out = s.substr(0, at) + "\"" + std::string(1 + rng() % 20000, char('a' + rng() % 26)) + "\"" + s.substr(at);
      break;
    }
    default:  // a copy of the value elsewhere
      out = s.substr(0, size ? rng() % size : 0) + value + s.substr(size ? rng() % size : 0);
  }
  if (out.size() > max_size) return LLVMFuzzerMutate(data, size, max_size);
  std::memcpy(data, out.data(), out.size());
  return out.size();
}

}  // namespace leman::fuzz

/// For a target that includes this header: libFuzzer calls it instead of its own mutator.
#define LEMAN_FUZZ_JSON_MUTATOR                                                                   \
  extern "C" size_t LLVMFuzzerCustomMutator(uint8_t* data, size_t size, size_t max_size, unsigned seed) { \
    return leman::fuzz::mutate_json(data, size, max_size, seed);                                   \
  }
