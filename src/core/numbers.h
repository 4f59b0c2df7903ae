// Numbers from text and from doubles, checked: a decimal number is only what a person writes as
// one (no hexadecimal, no "inf"), and a double becomes an integer only when it is one and fits.
#pragma once
#include <cstdint>
#include <string>
#include <string_view>

namespace leman {

/// Parses a whole decimal number ("-12", "0.5", "1e-3"; no sign '+', spaces, hexadecimal, "inf"
/// or "nan"). False when `text` is not one or is not finite as a double.
bool parse_decimal(std::string_view text, double& value);

/// Parses a whole decimal integer ("-12", "300"; digits only after an optional '-'). False when
/// `text` is not one or is outside [lo, hi].
bool parse_integer(std::string_view text, int64_t lo, int64_t hi, int64_t& value);

/// True when `v` is finite, a whole number and within [lo, hi]: then converting it is defined.
inline bool is_integer_within(double v, double lo, double hi) {
  return v >= lo && v <= hi && v == static_cast<double>(static_cast<int64_t>(v));
}

/// `v` rounded down to an int64 when that lies within [lo, hi] (|lo|, |hi| < 2^62); throws Error
/// "<what>: <v> is outside [lo, hi]" otherwise (NaN included). For sizes and counts computed in
/// double before they become integers.
int64_t checked_floor(double v, int64_t lo, int64_t hi, const std::string& what);

}  // namespace leman
