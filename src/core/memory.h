// Memory budgets: how much one piece of work (a grid, a block table, a mesh, a JSON document,
// the undo history) may take, checked from an estimate before anything is allocated, so a small
// hostile file cannot make LEMAN ask for gigabytes.
#pragma once
#include <cstdint>
#include <string>

namespace leman {

/// Bytes one allocation-heavy piece of work may take: LEMAN_MEMORY_LIMIT when it is set (bytes,
/// or a number with a K, M, G or T suffix: "2G", "512M"), else half the physical memory; never
/// more than half the process's address-space limit (RLIMIT_AS) when one is set. Throws Error
/// for a LEMAN_MEMORY_LIMIT that is not such a size.
uint64_t memory_budget();

/// Throws Error "<what> would need <N> MiB, more than the memory budget of <M> MiB: <remedy>
/// (or raise LEMAN_MEMORY_LIMIT)" when `bytes`, an estimate made before allocating, is over
/// `fraction` of memory_budget() (or not finite).
void check_memory(double bytes, const std::string& what, const std::string& remedy, double fraction = 1.0);

/// "12.3 MiB" (or KiB, GiB) for a byte count.
std::string format_bytes(double bytes);

/// Parses a size such as "1073741824", "512M" or "2G" (binary units); false when it is not one.
bool parse_size_bytes(const std::string& text, uint64_t& bytes);

}  // namespace leman
