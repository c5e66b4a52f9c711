#include "tests/support/vulkan_test.hpp"

#include <memory>

namespace jaguar::test {

Context& VulkanTest::context() {
  static std::unique_ptr<Context> ctx = std::make_unique<Context>(ContextOptions::fromEnvironment());
  return *ctx;
}

void VulkanTest::SetUp() { messages_at_start_ = context().validationLog().count(); }

void VulkanTest::TearDown() {
  auto messages = context().validationLog().messages();
  for (size_t i = messages_at_start_; i < messages.size(); ++i)
    ADD_FAILURE() << "validation message: " << messages[i];
}

size_t VulkanTest::takeValidationMessages() {
  const size_t n = context().validationLog().count() - messages_at_start_;
  context().validationLog().clear();
  messages_at_start_ = 0;
  return n;
}

std::vector<float> randomFloats(size_t n, uint64_t seed, float lo, float hi) {
  std::mt19937_64 rng(seed);
  std::vector<float> v(n);
  for (auto& x : v) x = lo + (hi - lo) * static_cast<float>((rng() >> 11) * 0x1.0p-53);
  return v;
}

std::vector<uint32_t> randomUints(size_t n, uint64_t seed, uint32_t max) {
  std::mt19937_64 rng(seed);
  std::vector<uint32_t> v(n);
  for (auto& x : v) x = static_cast<uint32_t>(rng() % (uint64_t(max) + 1));
  return v;
}

}  // namespace jaguar::test
