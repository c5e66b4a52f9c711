// A minimal parallel loop for the CPU stages (LSH hashing, vocabulary training and
// quantisation): one contiguous range per core, the first exception rethrown on the caller.
#pragma once

#include <cstdint>
#include <functional>

namespace jaguar {

/// Runs body(begin, end) over [0, n) cut into one range per core (one range when n is below
/// `min_per_thread` per extra thread). Rethrows the first exception a range threw.
void parallelFor(int64_t n, const std::function<void(int64_t, int64_t)>& body, int64_t min_per_thread = 16);

}  // namespace jaguar
