// The project's error type: a message a user can act on (file, key, value, what was expected).
#pragma once
#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>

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

/// Length of the well-formed UTF-8 sequence that starts at text[i] (RFC 3629: no overlong
/// forms, no surrogates, nothing past U+10FFFF), or 0 when the bytes there are not one.
size_t utf8_sequence(std::string_view text, size_t i);

/// How much of a value from an input a message quotes.
constexpr size_t kExcerptBytes = 80;

/// `text` as a message may quote it: at most about `max_bytes` bytes (then "... (N bytes)"),
/// valid UTF-8 throughout (bytes that are not, and control characters, written as \xNN), so a
/// 10 MB token or a binary file never ends up whole, or broken, in a message.
std::string excerpt(std::string_view text, size_t max_bytes = kExcerptBytes);

}  // namespace leman
