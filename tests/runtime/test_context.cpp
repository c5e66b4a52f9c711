#include <gtest/gtest.h>

#include <cstdlib>

#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class ContextTest : public test::VulkanTest {};

TEST_F(ContextTest, ChosenDeviceIsUsableAndReportsLimits) {
  const DeviceInfo& d = context().device();
  EXPECT_TRUE(d.usable()) << d.unusable_reason;
  EXPECT_FALSE(d.name.empty());
  EXPECT_GE(d.api_version, static_cast<uint32_t>(VK_API_VERSION_1_1));
  EXPECT_GE(d.max_storage_buffer_range, 1u << 27);  // the spec's minimum
  EXPECT_GT(d.subgroup_size, 0u);
  EXPECT_GT(d.max_compute_shared_memory_size, 0u);
  EXPECT_TRUE(d.compute_queue_family.has_value());
  if (d.isCpu()) {
    EXPECT_TRUE(d.unified_memory) << "lavapipe has one memory type for host and device";
  }
}

TEST_F(ContextTest, ValidationFollowsTheEnvironment) {
  const char* v = std::getenv("JAGUAR_VK_VALIDATION");
  EXPECT_EQ(context().validation(), v && std::string(v) == "1");
}

TEST_F(ContextTest, DeviceOverrideByNameAndIndex) {
  const DeviceInfo& d = context().device();
  ContextOptions by_name = ContextOptions::fromEnvironment();
  by_name.device = d.name.substr(0, 5);
  Context a(by_name);
  EXPECT_EQ(a.device().name.substr(0, 5), by_name.device);
  ContextOptions by_index = ContextOptions::fromEnvironment();
  by_index.device = std::to_string(d.index);
  Context b(by_index);
  EXPECT_EQ(b.device().index, d.index);
}

TEST_F(ContextTest, UnknownDeviceOverrideIsAClearError) {
  ContextOptions o = ContextOptions::fromEnvironment();
  o.device = "no-such-gpu-anywhere";
  try {
    Context c(o);
    FAIL() << "a context was made on a device that does not exist";
  } catch (const VulkanError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("matches no Vulkan device"), std::string::npos) << msg;
    EXPECT_NE(msg.find(context().device().name), std::string::npos) << msg;
  }
}

TEST(ErrorMessages, NameTheResultAndGiveAdvice) {
  try {
    check(VK_ERROR_OUT_OF_DEVICE_MEMORY, "allocating the pyramid");
    FAIL();
  } catch (const OutOfMemoryError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("allocating the pyramid failed"), std::string::npos) << msg;
    EXPECT_NE(msg.find("smaller batches"), std::string::npos) << msg;
    EXPECT_NE(msg.find("VK_ERROR_OUT_OF_DEVICE_MEMORY"), std::string::npos) << msg;
  }
  EXPECT_THROW(check(VK_ERROR_DEVICE_LOST, "x"), VulkanError);
  EXPECT_NO_THROW(check(VK_SUCCESS, "x"));
  EXPECT_NO_THROW(check(VK_INCOMPLETE, "x"));
  EXPECT_NE(describeResult(VK_ERROR_INCOMPATIBLE_DRIVER).find("mesa-vulkan-drivers"), std::string::npos);
}

}  // namespace
}  // namespace jaguar
