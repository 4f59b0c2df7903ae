#include "core/numbers.h"

#include <charconv>
#include <cmath>
#include <algorithm>
#include <cstdio>

#include "core/error.h"

namespace leman {
namespace {

// Roughly the power of ten of the first non-zero digit of a number of parse_decimal's grammar.
long decimal_exponent(std::string_view s) {
  size_t i = s[0] == '-' ? 1 : 0;
  long before = 0, zeros_after = 0;
  bool nonzero = false;
  for (; i < s.size() && s[i] >= '0' && s[i] <= '9'; ++i)
    if (nonzero || s[i] != '0') nonzero = true, ++before;
  if (i < s.size() && s[i] == '.') {
    for (++i; i < s.size() && s[i] >= '0' && s[i] <= '9' && !nonzero; ++i) {
      if (s[i] == '0') ++zeros_after;
      else nonzero = true;
    }
  }
  while (i < s.size() && s[i] != 'e' && s[i] != 'E') ++i;
  long exp = 0;
  if (i < s.size()) {
    ++i;
    const bool neg = i < s.size() && s[i] == '-';
    if (i < s.size() && (s[i] == '-' || s[i] == '+')) ++i;
    for (; i < s.size(); ++i) exp = std::min(exp * 10 + (s[i] - '0'), 100000000L);
    if (neg) exp = -exp;
  }
  return exp + (before > 0 ? before : -zeros_after - 1);
}

}  // namespace

bool parse_decimal(std::string_view s, double& value) {
  // The grammar first: [-] digits [. digits] [(e|E) [+|-] digits], a digit before or after the
  // point. std::from_chars alone would also take "inf", "nan" and hexadecimal-looking forms.
  size_t i = 0;
  if (i < s.size() && s[i] == '-') ++i;
  size_t digits = 0;
  while (i < s.size() && s[i] >= '0' && s[i] <= '9') ++i, ++digits;
  if (i < s.size() && s[i] == '.') {
    ++i;
    while (i < s.size() && s[i] >= '0' && s[i] <= '9') ++i, ++digits;
  }
  if (digits == 0) return false;
  if (i < s.size() && (s[i] == 'e' || s[i] == 'E')) {
    ++i;
    if (i < s.size() && (s[i] == '+' || s[i] == '-')) ++i;
    size_t exp = 0;
    while (i < s.size() && s[i] >= '0' && s[i] <= '9') ++i, ++exp;
    if (exp == 0) return false;
  }
  if (i != s.size()) return false;
  double v = 0;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ptr != s.data() + s.size() || (ec != std::errc() && ec != std::errc::result_out_of_range)) return false;
  if (ec == std::errc::result_out_of_range) {
    // Too large (refused) or too small (the nearest double is zero): from_chars leaves v alone,
    // so tell them apart by the decimal exponent of the leading digit.
    return decimal_exponent(s) < 0 ? (value = 0, true) : false;
  }
  if (!std::isfinite(v)) return false;
  value = v;
  return true;
}

bool parse_integer(std::string_view s, int64_t lo, int64_t hi, int64_t& value) {
  size_t i = s.size() > 0 && s[0] == '-' ? 1 : 0;
  if (i == s.size()) return false;
  for (size_t k = i; k < s.size(); ++k)
    if (s[k] < '0' || s[k] > '9') return false;
  int64_t v = 0;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size() || v < lo || v > hi) return false;
  value = v;
  return true;
}

int64_t checked_floor(double v, int64_t lo, int64_t hi, const std::string& what) {
  const double f = std::floor(v);
  if (!(f >= double(lo) && f <= double(hi))) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    throw Error(what + ": " + buf + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return int64_t(f);
}

}  // namespace leman
