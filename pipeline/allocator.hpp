// Heap settings for the programs: keep freed memory for reuse.
//
// Why: glibc serves large allocations (above a threshold that starts at 128 KiB and adapts)
// with fresh mmap'd pages and returns freed heap tops to the system. A SIFT extraction
// allocates and frees tens of MiB of pyramid each call, so with fresh pages every call pays
// the page faults again, which are slow on a VM (docs/performance.md, "SIFT", has the effect).
// The cost: up to M_TRIM_THRESHOLD of freed memory stays in the process.
#pragma once

namespace jaguar {

/// glibc mallopt: allocations up to 32 MiB (glibc's largest threshold) come from the heap, up to 1 GiB
/// of free heap top is kept, and threads share one arena per core (two at least). Call once, first
/// thing in main, before any thread starts. Returns false where the settings are not
/// available (another C library) or were refused.
bool keepFreedMemory();

}  // namespace jaguar
