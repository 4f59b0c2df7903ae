// Progress reporting and cancellation for long work (bake, level-set builds).
#pragma once
#include <atomic>
#include <functional>
#include <string>

namespace leman {

/// Thrown when the user cancels long work; the work leaves its inputs untouched.
struct Cancelled {};

/// Reports fraction done in [0, 1] with a short stage label; returns false to cancel.
using ProgressFn = std::function<bool(double fraction, const std::string& stage)>;

/// Calls `fn` if set; throws Cancelled when it asks to stop.
inline void report_progress(const ProgressFn& fn, double fraction, const std::string& stage) {
  if (fn && !fn(fraction, stage)) throw Cancelled{};
}

}  // namespace leman
