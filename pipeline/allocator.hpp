// Heap settings for the programs: keep freed memory for reuse.
//
// Why: glibc serves large allocations (above a threshold that starts at 128 KiB and adapts)
// with fresh mmap'd pages and returns freed heap tops to the system. A SIFT extraction
// allocates and frees tens of MiB of pyramid each call, so with fresh pages every call pays
// the page faults again, which are slow on a VM. After a lavapipe context had run in the
// process, OpenCV's SIFT at 400x533 took 185-267 ms against 73-107 ms before (2-core VM,
// same run); with these settings it took 68-75 ms in every phase, and `jaguar-bench sift`'s
// OpenCV column went from 238 to 75 ms (lavapipe's from 476 to 429) in two runs the same
// minute. At 1536x1024 (a doubled 3072x2048 first octave: some 350 MiB of pyramid) a 256 MiB
// trim threshold was not enough: in some heap states OpenCV's SIFT took 705-742 ms there
// against 183-194 ms, 100,000 page faults a call; with 1 GiB, 187 ms again. The cost: up to
// M_TRIM_THRESHOLD of freed memory stays in the process.
#pragma once

namespace jaguar {

/// glibc mallopt: allocations up to 32 MiB (glibc's largest threshold) come from the heap, and up to 1 GiB
/// of free heap top is kept. Call once, first thing in main. Returns false where the settings are not
/// available (another C library) or were refused.
bool keepFreedMemory();

}  // namespace jaguar
