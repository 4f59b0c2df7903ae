#include "core/memory.h"

#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "core/error.h"

namespace leman {

bool parse_size_bytes(const std::string& text, uint64_t& bytes) {
  size_t i = 0;
  uint64_t v = 0;
  while (i < text.size() && text[i] >= '0' && text[i] <= '9') {
    if (v > (uint64_t(1) << 50)) return false;  // past a petabyte: a typo, not a budget
    v = v * 10 + uint64_t(text[i] - '0');
    ++i;
  }
  if (i == 0) return false;
  int shift = 0;
  if (i < text.size()) {
    const char u = text[i];
    shift = u == 'K' || u == 'k' ? 10 : u == 'M' || u == 'm' ? 20 : u == 'G' || u == 'g' ? 30
          : u == 'T' || u == 't' ? 40 : -1;
    if (shift < 0) return false;
    ++i;
    if (i < text.size() && (text[i] == 'i' || text[i] == 'B')) ++i;  // "2GiB", "2GB"
    if (i < text.size() && text[i] == 'B') ++i;
  }
  if (i != text.size() || v == 0 || v > (uint64_t(1) << (60 - shift))) return false;
  bytes = v << shift;
  return true;
}

uint64_t memory_budget() {
  uint64_t budget = 0;
  if (const char* env = std::getenv("LEMAN_MEMORY_LIMIT"); env && *env) {
    check(parse_size_bytes(env, budget),
          std::string("LEMAN_MEMORY_LIMIT: expected a size such as 2G, 512M or 1073741824, got '") +
              excerpt(env) + "'");
  } else {
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
    budget = pages > 0 && page > 0 ? uint64_t(pages) * uint64_t(page) / 2 : uint64_t(4) << 30;
  }
  // A process started under an address-space limit (ulimit -v) has less: libraries, thread
  // stacks and the allocator's arenas take their share of it, so only half goes to one task.
  rlimit as{};
  if (::getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY)
    budget = std::min<uint64_t>(budget, uint64_t(as.rlim_cur) / 2);
  return budget;
}

std::string format_bytes(double bytes) {
  char buf[64];
  if (!std::isfinite(bytes)) return "an unbounded amount";
  if (bytes >= double(uint64_t(1) << 30)) std::snprintf(buf, sizeof buf, "%.1f GiB", bytes / double(uint64_t(1) << 30));
  else if (bytes >= double(1 << 20)) std::snprintf(buf, sizeof buf, "%.1f MiB", bytes / double(1 << 20));
  else std::snprintf(buf, sizeof buf, "%.1f KiB", bytes / 1024.0);
  return buf;
}

void check_memory(double bytes, const std::string& what, const std::string& remedy, double fraction) {
  const double budget = double(memory_budget()) * fraction;
  if (std::isfinite(bytes) && bytes <= budget) return;
  throw Error(what + " would need " + format_bytes(bytes) + ", more than the memory budget of " +
              format_bytes(budget) + ": " + remedy + " (or raise LEMAN_MEMORY_LIMIT)");
}

}  // namespace leman
