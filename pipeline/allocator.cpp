#include "pipeline/allocator.hpp"

#include <cstdlib>  // defines __GLIBC__ on glibc
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace jaguar {

bool keepFreedMemory() {
#if defined(__GLIBC__)
  // Setting either also turns off glibc's adaptive threshold.
  return mallopt(M_MMAP_THRESHOLD, 32 << 20) == 1 && mallopt(M_TRIM_THRESHOLD, 1 << 30) == 1;  // 1 GiB
#else
  return false;
#endif
}

}  // namespace jaguar
