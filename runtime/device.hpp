// What a physical device is and offers, and the rule that picks one.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "runtime/vk.hpp"

namespace jaguar {

/// The limits and features of a physical device that Jaguar relies on or reports.
struct DeviceInfo {
  uint32_t index = 0;  ///< position in vkEnumeratePhysicalDevices order
  std::string name;
  VkPhysicalDeviceType type = VK_PHYSICAL_DEVICE_TYPE_OTHER;
  uint32_t api_version = 0;
  uint32_t driver_version = 0;
  uint32_t vendor_id = 0;
  uint32_t device_id = 0;

  // Limits (VkPhysicalDeviceLimits and the subgroup properties).
  uint64_t max_storage_buffer_range = 0;
  uint64_t max_memory_allocation_size = 0;
  uint64_t max_buffer_size = ~0ull;  ///< maintenance4 (Vulkan 1.3); unlimited before
  uint64_t min_storage_buffer_offset_alignment = 0;
  uint64_t max_texel_buffer_elements = 0;
  uint64_t min_texel_buffer_offset_alignment = 0;
  uint32_t max_push_constants_size = 0;
  uint32_t max_compute_shared_memory_size = 0;
  uint32_t max_compute_workgroup_invocations = 0;
  uint32_t max_compute_workgroup_size[3] = {0, 0, 0};
  uint32_t max_compute_workgroup_count[3] = {0, 0, 0};
  uint32_t subgroup_size = 0;
  float timestamp_period_ns = 0;      ///< nanoseconds per timestamp tick
  uint32_t timestamp_valid_bits = 0;  ///< of the chosen compute queue family; 0 = none

  // Memory.
  uint64_t device_local_bytes = 0;  ///< size of the largest device-local heap
  /// One memory serves device and host (CPU drivers, integrated GPUs): buffers are mapped
  /// directly and no staging copies are made.
  bool unified_memory = false;

  // Optional features, enabled when present.
  bool shader_int8 = false;
  bool shader_float16 = false;
  bool shader_int64 = false;
  bool storage_buffer_8bit = false;
  bool storage_buffer_16bit = false;

  /// Compute queue family used, and whether the device meets Jaguar's needs at all.
  std::optional<uint32_t> compute_queue_family;
  /// Empty when usable; otherwise why not (e.g. "no subgroup arithmetic in compute shaders").
  std::string unusable_reason;

  bool usable() const { return unusable_reason.empty(); }
  bool isCpu() const { return type == VK_PHYSICAL_DEVICE_TYPE_CPU; }
};

/// "discrete GPU", "integrated GPU", "virtual GPU", "CPU", "other".
const char* deviceTypeName(VkPhysicalDeviceType type);

/// "1.3.230"
std::string versionString(uint32_t version);

/// Picks a device: `override_spec` (the value of JAGUAR_VK_DEVICE) is an index or a
/// case-insensitive substring of the name; empty means the best usable device by type
/// (discrete, then integrated, then virtual, then CPU). Throws VulkanError naming the
/// devices when nothing matches or the match is unusable.
uint32_t chooseDevice(const std::vector<DeviceInfo>& devices, const std::string& override_spec);

/// Reads the properties, limits and features of one physical device.
DeviceInfo describeDevice(VkPhysicalDevice device, uint32_t index);

}  // namespace jaguar
