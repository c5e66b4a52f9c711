// A fixture for tests that use the device: one Context per test process (made from the
// environment, so ctest's JAGUAR_VK_VALIDATION=1 applies), and a check after every test
// that the validation layer reported nothing.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

#include "runtime/context.hpp"

namespace jaguar::test {

class VulkanTest : public ::testing::Test {
 public:
  /// The process-wide context; made on first use.
  static Context& context();

 protected:
  void SetUp() override;
  void TearDown() override;
  /// Expect the validation messages added since SetUp to be exactly `n` (and forget them),
  /// for tests that provoke the layer on purpose.
  size_t takeValidationMessages();

 private:
  size_t messages_at_start_ = 0;
};

/// Fresh pseudo-random floats in [lo, hi), reproducible from the seed.
std::vector<float> randomFloats(size_t n, uint64_t seed, float lo = -1.0f, float hi = 1.0f);
/// Fresh pseudo-random uints in [0, max].
std::vector<uint32_t> randomUints(size_t n, uint64_t seed, uint32_t max);

/// A byte pattern written into output buffers before a dispatch, so that an element the
/// kernel fails to write is caught: as float it is a NaN, as uint 0xDEADBEEF.
inline constexpr uint32_t kPoison = 0xDEADBEEFu;

}  // namespace jaguar::test
