// Counts heap allocations made through malloc and its relatives (operator new and Eigen call
// malloc), on every thread. Unavailable under AddressSanitizer, which owns malloc itself.
#pragma once

namespace leman::testing {

/// Whether allocations are being counted in this build.
bool counting_allocations();
/// Allocations made since the program started.
long allocations();

}  // namespace leman::testing
