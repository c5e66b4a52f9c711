#include "pipeline/allocator.hpp"

#include <algorithm>
#include <cstdlib>  // defines __GLIBC__ on glibc
#include <thread>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace jaguar {

bool keepFreedMemory() {
#if defined(__GLIBC__)
  // Setting either also turns off glibc's adaptive threshold. Arenas: glibc gives threads
  // arenas of their own, up to 8 per core; in a CPU-backend server that left SIFT's pyramid
  // (OpenCV's blurs and differences) on fresh pages on every request, each paying its page
  // faults again (docs/performance.md, "Real references, host and device").
  // One arena for all made lavapipe's threads wait on its lock; one per core (two at least)
  // does neither.
  const int arenas = std::max(2, int(std::thread::hardware_concurrency()));
  return mallopt(M_MMAP_THRESHOLD, 32 << 20) == 1 && mallopt(M_TRIM_THRESHOLD, 1 << 30) == 1 &&  // 1 GiB
         mallopt(M_ARENA_MAX, arenas) == 1;
#else
  return false;
#endif
}

}  // namespace jaguar
