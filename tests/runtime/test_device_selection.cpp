#include <gtest/gtest.h>

#include "runtime/device.hpp"
#include "runtime/error.hpp"

namespace jaguar {
namespace {

DeviceInfo fake(uint32_t index, std::string name, VkPhysicalDeviceType type, uint64_t memory = 1 << 30,
                std::string unusable = "") {
  DeviceInfo d;
  d.index = index;
  d.name = std::move(name);
  d.type = type;
  d.device_local_bytes = memory;
  d.unusable_reason = std::move(unusable);
  return d;
}

const std::vector<DeviceInfo> kMachine = {
    fake(0, "llvmpipe (LLVM 15.0.6, 256 bits)", VK_PHYSICAL_DEVICE_TYPE_CPU),
    fake(1, "Intel(R) UHD Graphics 630", VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU),
    fake(2, "NVIDIA GeForce GTX 1080 Ti", VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU),
    fake(3, "Virtio GPU", VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU),
};

TEST(DeviceSelection, PrefersDiscreteThenIntegratedThenVirtualThenCpu) {
  EXPECT_EQ(chooseDevice(kMachine, ""), 2u);
  auto no_discrete = kMachine;
  no_discrete.erase(no_discrete.begin() + 2);
  no_discrete[2].index = 2;
  EXPECT_EQ(chooseDevice(no_discrete, ""), 1u);
  std::vector<DeviceInfo> cpu_and_virtual = {kMachine[0], kMachine[3]};
  cpu_and_virtual[1].index = 1;
  EXPECT_EQ(chooseDevice(cpu_and_virtual, ""), 1u);
  EXPECT_EQ(chooseDevice({kMachine[0]}, ""), 0u);
}

TEST(DeviceSelection, AmongEqualTypesPrefersMoreMemory) {
  std::vector<DeviceInfo> two = {fake(0, "small", VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU, 4ull << 30),
                                 fake(1, "large", VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU, 24ull << 30)};
  EXPECT_EQ(chooseDevice(two, ""), 1u);
}

TEST(DeviceSelection, SkipsUnusableDevices) {
  auto devices = kMachine;
  devices[2].unusable_reason = "Vulkan 1.0.0 (1.1 is needed)";
  EXPECT_EQ(chooseDevice(devices, ""), 1u);
}

TEST(DeviceSelection, OverrideByIndexOrNameSubstring) {
  EXPECT_EQ(chooseDevice(kMachine, "0"), 0u);
  EXPECT_EQ(chooseDevice(kMachine, "3"), 3u);
  EXPECT_EQ(chooseDevice(kMachine, "llvmpipe"), 0u);
  EXPECT_EQ(chooseDevice(kMachine, "geforce"), 2u);  // case-insensitive
  EXPECT_EQ(chooseDevice(kMachine, "UHD"), 1u);
}

TEST(DeviceSelection, BadOverrideListsTheDevices) {
  for (const char* spec : {"7", "radeon"}) {
    try {
      chooseDevice(kMachine, spec);
      FAIL() << spec << " matched a device";
    } catch (const VulkanError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("JAGUAR_VK_DEVICE"), std::string::npos) << msg;
      EXPECT_NE(msg.find("GTX 1080 Ti"), std::string::npos) << msg;
      EXPECT_NE(msg.find("llvmpipe"), std::string::npos) << msg;
    }
  }
}

TEST(DeviceSelection, OverrideOfAnUnusableDeviceSaysWhy) {
  auto devices = kMachine;
  devices[0].unusable_reason = "no compute queue";
  try {
    chooseDevice(devices, "llvmpipe");
    FAIL() << "an unusable device was chosen";
  } catch (const VulkanError& e) {
    EXPECT_NE(std::string(e.what()).find("no compute queue"), std::string::npos) << e.what();
  }
}

TEST(DeviceSelection, NoDeviceSaysWhatToInstall) {
  try {
    chooseDevice({}, "");
    FAIL();
  } catch (const VulkanError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("mesa-vulkan-drivers"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--backend cpu"), std::string::npos) << msg;
  }
}

TEST(DeviceSelection, NothingUsable) {
  std::vector<DeviceInfo> devices = {
      fake(0, "old", VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU, 1 << 30, "Vulkan 1.0.0")};
  EXPECT_THROW(chooseDevice(devices, ""), VulkanError);
}

}  // namespace
}  // namespace jaguar
