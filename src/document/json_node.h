// Reading JSON documents so every error names the file, the JSON path and what was expected:
// a Node is a value of a parsed document with its path ("muscles[2].axes").
#pragma once
#include <cmath>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <string>

#include "core/error.h"
#include "core/types.h"

namespace leman::model {

using json = nlohmann::json;

/// Parses JSON text; a syntax error is reported as "<name>:<line>:<column>: malformed JSON (...)".
json parse_json(const std::string& text, const std::string& name);

/// A value of a document, with its JSON path in the file `file`. The reads check the type and
/// range and throw Error "<file>: <path>: expected <what>, got <value>".
class Node {
 public:
  Node(const json& j, std::string path, const std::string& file)
      : j_(&j), path_(std::move(path)), file_(&file) {}

  const json& raw() const { return *j_; }
  const std::string& path() const { return path_; }

  [[noreturn]] void fail(const std::string& expected) const {
    std::string got = j_->dump();
    if (got.size() > 60) got = got.substr(0, 57) + "...";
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
  std::string child(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  const json* j_;
  std::string path_;
  const std::string* file_;
};

}  // namespace leman::model
