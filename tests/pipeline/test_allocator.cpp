#include <gtest/gtest.h>

#include <cstdlib>

#include "pipeline/allocator.hpp"

namespace jaguar {
namespace {

// The programs call keepFreedMemory first thing; on glibc (Debian, CI) the settings must take,
// or every SIFT call pays its page faults again (pipeline/allocator.hpp).
TEST(Allocator, KeepFreedMemoryTakesOnGlibc) {
#if defined(__GLIBC__)
  EXPECT_TRUE(keepFreedMemory());
#else
  EXPECT_FALSE(keepFreedMemory());
#endif
}

}  // namespace
}  // namespace jaguar
