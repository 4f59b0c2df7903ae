// A structure-aware mutator for the BVH target (libFuzzer's LLVMFuzzerCustomMutator): most
// mutations are libFuzzer's own; the rest build what byte-level mutation rarely does - a
// hierarchy thousands of joints deep or a root with thousands of children (braces balanced),
// a whole consistent file of random shape, numbers at and past the edges, absurd frame counts
// and frame times.
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>

extern "C" size_t LLVMFuzzerMutate(uint8_t* data, size_t size, size_t max_size);

namespace leman::fuzz {

inline const char* edge_number(std::mt19937& rng) {
  static const char* const numbers[] = {"1e308", "-1e308", "1e309", "nan", "inf", "-inf", "1e-320", "-0",
                                        "1e9", "1e10", "99999999999999999999", "0x10", "1e7", "4e-324"};
  return numbers[rng() % (sizeof numbers / sizeof *numbers)];
}

// A joint's header: its name, offset and channels, up to its opening brace's line.
inline std::string joint_head(std::mt19937& rng, size_t k, int channels) {
  static const char* const rot[] = {"Zrotation", "Xrotation", "Yrotation"};
  std::string h = "JOINT j" + std::to_string(k) + "\n{\nOFFSET 0 " + std::to_string(1 + rng() % 3) + " 0\nCHANNELS " +
                  std::to_string(channels);
  for (int c = 0; c < channels; ++c) h += std::string(" ") + rot[c % 3];
  return h + "\n";
}

// A whole BVH of random shape: a chain `depth` deep under each of `width` root children, every
// joint with `channels` rotation channels, `frames` frames of consistent rows.
inline std::string random_bvh(std::mt19937& rng, size_t max_size) {
  size_t depth = 1 + rng() % (rng() % 2 ? 4000 : 20), width = 1 + rng() % (rng() % 2 ? 3000 : 4);
  // About 80 bytes a joint: keep the whole within max_size, the deep or the wide shape kept.
  if (80 * depth * width > max_size) {
    if (depth >= width) depth = std::max<size_t>(1, max_size / (80 * width));
    else width = std::max<size_t>(1, max_size / (80 * depth));
  }
  const int channels = int(rng() % 4);
  const size_t frames = rng() % 4;
  std::string s = "HIERARCHY\nROOT hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n";
  size_t joints = 0;
  for (size_t w = 0; w < width && s.size() < max_size; ++w) {
    for (size_t d = 0; d < depth && s.size() < max_size; ++d) s += joint_head(rng, joints++, channels);
    s += "End Site\n{\nOFFSET 0 1 0\n}\n";
    for (size_t d = 0; d < depth; ++d) s += "}\n";
  }
  s += "}\nMOTION\nFrames: " + std::to_string(frames) + "\nFrame Time: 0.0333\n";
  const size_t per_frame = 6 + joints * size_t(channels);
  for (size_t f = 0; f < frames && s.size() < max_size; ++f) {
    for (size_t c = 0; c < per_frame && s.size() < max_size; ++c)
      s += (c ? " " : "") + std::string(rng() % 50 == 0 ? edge_number(rng) : std::to_string(int(rng() % 360) - 180).c_str());
    s += "\n";
  }
  return s;
}

// The span of the joint block that starts at the "JOINT" at or after `from` (to its matching
// closing brace), or false.
inline bool joint_block(const std::string& s, size_t from, size_t& a, size_t& b) {
  a = s.find("JOINT", from);
  if (a == std::string::npos) return false;
  const size_t open = s.find('{', a);
  if (open == std::string::npos) return false;
  int depth = 0;
  for (size_t i = open; i < s.size(); ++i) {
    if (s[i] == '{') ++depth;
    else if (s[i] == '}' && --depth == 0) {
      b = i + 1;
      return true;
    }
  }
  return false;
}

inline size_t mutate_bvh(uint8_t* data, size_t size, size_t max_size, unsigned seed) {
  std::mt19937 rng(seed);
  if (rng() % 4 != 0) return LLVMFuzzerMutate(data, size, max_size);
  const std::string s(reinterpret_cast<const char*>(data), size);
  std::string out;
  size_t a = 0, b = 0;
  const bool block = joint_block(s, size ? rng() % size : 0, a, b) || joint_block(s, 0, a, b);
  switch (rng() % 5) {
    case 0:
      out = random_bvh(rng, max_size);
      break;
    case 1: {  // deep: the block inside many joints
      if (!block) return LLVMFuzzerMutate(data, size, max_size);
      const size_t n = 1 + rng() % 3000;
      std::string open, close;
      for (size_t i = 0; i < n && open.size() < max_size; ++i) {
        open += joint_head(rng, 100000 + i, 3);
        close += "}\n";
      }
      out = s.substr(0, a) + open + s.substr(a, b - a) + "\n" + close + s.substr(b);
      break;
    }
    case 2: {  // wide: the block repeated as siblings
      if (!block) return LLVMFuzzerMutate(data, size, max_size);
      const size_t n = 2 + rng() % 4000;
      std::string many;
      for (size_t i = 0; i < n && many.size() < max_size; ++i) many += s.substr(a, b - a) + "\n";
      out = s.substr(0, a) + many + s.substr(b);
      break;
    }
    case 3: {  // a number at or past the edges
      const size_t at = size ? rng() % size : 0;
      out = s.substr(0, at) + " " + edge_number(rng) + " " + s.substr(at);
      break;
    }
    default: {  // absurd frame counts and frame times
      static const char* const lines[] = {"Frames: 4294967297", "Frames: -1", "Frames: 99999999999", "Frame Time: 0",
                                          "Frame Time: -1", "Frame Time: 1e-300", "Frame Time: nan", "Frames: 1e9"};
      const size_t at = s.find(rng() % 2 ? "Frames:" : "Frame Time:");
      const std::string line = lines[rng() % (sizeof lines / sizeof *lines)];
      if (at == std::string::npos) {
        out = s + "\n" + line + "\n";
      } else {
        const size_t end = s.find('\n', at);
        out = s.substr(0, at) + line + (end == std::string::npos ? "" : s.substr(end));
      }
    }
  }
  if (out.size() > max_size) return LLVMFuzzerMutate(data, size, max_size);
  std::memcpy(data, out.data(), out.size());
  return out.size();
}

}  // namespace leman::fuzz

/// For a target that includes this header: libFuzzer calls it instead of its own mutator.
#define LEMAN_FUZZ_BVH_MUTATOR                                                                    \
  extern "C" size_t LLVMFuzzerCustomMutator(uint8_t* data, size_t size, size_t max_size, unsigned seed) { \
    return leman::fuzz::mutate_bvh(data, size, max_size, seed);                                    \
  }
