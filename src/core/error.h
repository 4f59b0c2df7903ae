// The project's error type: a message a user can act on (file, key, value, what was expected).
#pragma once
#include <stdexcept>
#include <string>

namespace leman {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

/// Throws Error(message) when `ok` is false. For preconditions and external input.
inline void check(bool ok, const std::string& message) {
  if (!ok) throw Error(message);
}
/// The same for a literal message: nothing is built unless it throws (hot paths never allocate).
inline void check(bool ok, const char* message) {
  if (!ok) throw Error(message);
}

}  // namespace leman
