// Reading JSON documents: the one reader every JSON input goes through (scenes, command
// scripts, event files, socket messages, bake.json, retarget maps), with a size limit, a depth
// limit, a memory estimate checked before the document is built and UTF-8 checked, so no input
// can make LEMAN recurse, allocate or quote without bound; and a Node, a value of a parsed
// document with its path ("muscles[2].axes"), so every error names the file, the JSON path and
// what was expected.
#pragma once
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <string>

#include "core/error.h"
#include "core/types.h"

namespace leman::model {

using json = nlohmann::json;

/// Deepest nesting of arrays and objects any JSON input may have.
constexpr int kMaxJsonDepth = 64;
/// Largest JSON text LEMAN reads (256 MiB); the memory its document would take is checked too.
constexpr uint64_t kMaxJsonBytes = uint64_t(256) << 20;

struct JsonOptions {
  /// What the text is, as errors call it: "malformed <what> (...)".
  std::string what = "JSON";
  /// The text is one line whose `name` already says where it is ("script.txt:3"): errors give
  /// the column inside the message instead of a "<line>:<column>:" prefix.
  bool one_line = false;
  int max_depth = kMaxJsonDepth;
  uint64_t max_bytes = kMaxJsonBytes;
};

/// Parses JSON text. Errors (Error) read "<name>:<line>:<column>: malformed JSON (<why>)" for a
/// syntax error (the parser's message, quoting at most a few dozen bytes of the input), a number
/// too large for a double, bytes that are not UTF-8 ("invalid UTF-8 at byte N") or nesting deeper
/// than options.max_depth; text longer than options.max_bytes, or a document whose estimated size
/// is past a quarter of the memory budget, is refused before it is built. The parse itself is
/// iterative, and every document it returns is at most max_depth deep, so nothing that walks it
/// (dump, copy, compare, destroy) recurses deeper.
json parse_json(const std::string& text, const std::string& name, const JsonOptions& options = {});

/// Reads a JSON file (core/files.h read_file: a regular file, its size checked first) and
/// parses it as parse_json does, errors naming `path`.
json read_json_file(const std::string& path, const JsonOptions& options = {});

/// A value as a message quotes it: its JSON text, at most about `max_bytes` bytes (strings cut
/// inside), built without writing out the whole value.
std::string json_excerpt(const json& value, size_t max_bytes = kExcerptBytes);

/// value.dump(indent), never throwing: strings that are not valid UTF-8 have the bad bytes
/// replaced by U+FFFD. For replies and files made from input that may hold such strings.
std::string dump_json(const json& value, int indent = -1);

/// A value of a document, with its JSON path in the file `file`. The reads check the type and
/// range and throw Error "<file>: <path>: expected <what>, got <value>".
class Node {
 public:
  Node(const json& j, std::string path, const std::string& file)
      : j_(&j), path_(std::move(path)), file_(&file) {}

  const json& raw() const { return *j_; }
  const std::string& path() const { return path_; }

  [[noreturn]] void fail(const std::string& expected) const {
    const std::string got = json_excerpt(*j_);
    throw Error(*file_ + ": " + (path_.empty() ? "(top level)" : path_) + ": expected " +
                expected + ", got " + got);
  }
  [[noreturn]] void fail_plain(const std::string& what) const {
    throw Error(*file_ + ": " + (path_.empty() ? "(top level)" : path_) + ": " + what);
  }

  /// Checks this is an object whose keys are all in `allowed`.
  void object(std::initializer_list<const char*> allowed) const {
    if (!j_->is_object()) fail("an object");
    for (auto it = j_->begin(); it != j_->end(); ++it) {
      bool ok = false;
      for (const char* a : allowed) ok = ok || it.key() == a;
      if (!ok) {
        std::string list;
        for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
        Node(*it, child(it.key()), *file_).fail_plain("unknown key (expected one of: " + list + ")");
      }
    }
  }
  bool has(const char* key) const { return j_->contains(key) && !(*j_)[key].is_null(); }
  Node operator[](const char* key) const {
    if (!j_->contains(key)) {
      Node(*j_, path_, *file_).fail_plain(std::string("missing required key '") + key + "'");
    }
    return Node((*j_)[key], child(key), *file_);
  }
  /// Calls f(key, child) for each entry of an object.
  template <typename F>
  void each(F f) const {
    for (auto it = j_->begin(); it != j_->end(); ++it) f(it.key(), Node(*it, child(it.key()), *file_));
  }
  Node at(size_t i) const { return Node((*j_)[i], path_ + "[" + std::to_string(i) + "]", *file_); }
  size_t array(const std::string& what) const {
    if (!j_->is_array()) fail("an array of " + what);
    return j_->size();
  }

  double number(double lo, double hi, const std::string& what) const {
    if (!j_->is_number()) fail(what);
    const double v = j_->get<double>();
    if (!std::isfinite(v) || v < lo || v > hi) fail(what);
    return v;
  }
  int integer(int lo, int hi, const std::string& what) const {
    if (!j_->is_number_integer()) fail(what);
    const auto v = j_->get<long long>();
    if (v < lo || v > hi) fail(what);
    return int(v);
  }
  std::string string(const std::string& what) const {
    if (!j_->is_string()) fail(what);
    return j_->get<std::string>();
  }
  bool boolean() const {
    if (!j_->is_boolean()) fail("true or false");
    return j_->get<bool>();
  }
  Vec3 vec3(double lo, double hi, const std::string& what) const {
    if (!j_->is_array() || j_->size() != 3) fail(what);
    Vec3 v;
    for (size_t i = 0; i < 3; ++i) {
      const json& e = (*j_)[i];
      if (!e.is_number() || !std::isfinite(e.get<double>()) || e.get<double>() < lo ||
          e.get<double>() > hi)
        fail(what);
      v[long(i)] = e.get<double>();
    }
    return v;
  }

 private:
  // Keys come from the input: a path quotes at most an excerpt of each.
  std::string child(const std::string& key) const {
    const std::string k = excerpt(key);
    return path_.empty() ? k : path_ + "." + k;
  }
  const json* j_;
  std::string path_;
  const std::string* file_;
};

}  // namespace leman::model
