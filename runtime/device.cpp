#include "runtime/device.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>

#include "runtime/error.hpp"

namespace jaguar {

using namespace vk;

const char* deviceTypeName(VkPhysicalDeviceType type) {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return "discrete GPU";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return "integrated GPU";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return "virtual GPU";
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return "CPU";
    default:
      return "other";
  }
}

std::string versionString(uint32_t v) {
  return std::to_string(VK_API_VERSION_MAJOR(v)) + "." + std::to_string(VK_API_VERSION_MINOR(v)) + "." +
         std::to_string(VK_API_VERSION_PATCH(v));
}

namespace {

int typeRank(VkPhysicalDeviceType type) {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return 0;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return 1;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return 2;
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return 3;
    default:
      return 4;
  }
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string listing(const std::vector<DeviceInfo>& devices) {
  std::string out;
  for (const auto& d : devices) {
    out += "\n  [" + std::to_string(d.index) + "] " + d.name + " (" + deviceTypeName(d.type) + ")";
    if (!d.usable()) out += " - unusable: " + d.unusable_reason;
  }
  return out.empty() ? std::string("\n  (none)") : out;
}

}  // namespace

uint32_t chooseDevice(const std::vector<DeviceInfo>& devices, const std::string& spec) {
  if (devices.empty())
    throw VulkanError(
        "no Vulkan device found: install mesa-vulkan-drivers for the CPU driver (lavapipe) "
        "or your GPU's Vulkan driver, or use the CPU backend (--backend cpu, in the programs that have it)");
  if (!spec.empty()) {
    const DeviceInfo* match = nullptr;
    uint32_t index = 0;
    auto [end, ec] = std::from_chars(spec.data(), spec.data() + spec.size(), index);
    if (ec == std::errc() && end == spec.data() + spec.size()) {
      if (index < devices.size()) match = &devices[index];
    } else {
      for (const auto& d : devices)
        if (lower(d.name).find(lower(spec)) != std::string::npos) {
          match = &d;
          break;
        }
    }
    if (!match)
      throw VulkanError(
          "JAGUAR_VK_DEVICE=\"" + spec +
          "\" matches no Vulkan device; it takes an index or part of a name:" + listing(devices));
    if (!match->usable())
      throw VulkanError("JAGUAR_VK_DEVICE=\"" + spec + "\" selects " + match->name +
                        ", which cannot run Jaguar: " + match->unusable_reason +
                        "; choose another device:" + listing(devices));
    return match->index;
  }
  const DeviceInfo* best = nullptr;
  for (const auto& d : devices) {
    if (!d.usable()) continue;
    if (!best || typeRank(d.type) < typeRank(best->type) ||
        (typeRank(d.type) == typeRank(best->type) && d.device_local_bytes > best->device_local_bytes))
      best = &d;
  }
  if (!best)
    throw VulkanError(
        "no Vulkan device can run Jaguar:" + listing(devices) +
        "\nupdate the driver, or use the CPU backend (--backend cpu, in the programs that have it)");
  return best->index;
}

DeviceInfo describeDevice(VkPhysicalDevice device, uint32_t index) {
  DeviceInfo info;
  info.index = index;

  VkPhysicalDeviceProperties props{};
  vkGetPhysicalDeviceProperties(device, &props);
  info.name = props.deviceName;
  info.type = props.deviceType;
  info.api_version = props.apiVersion;
  info.driver_version = props.driverVersion;
  info.vendor_id = props.vendorID;
  info.device_id = props.deviceID;
  const VkPhysicalDeviceLimits& l = props.limits;
  info.max_storage_buffer_range = l.maxStorageBufferRange;
  info.min_storage_buffer_offset_alignment = l.minStorageBufferOffsetAlignment;
  info.max_texel_buffer_elements = l.maxTexelBufferElements;
  info.min_texel_buffer_offset_alignment = l.minTexelBufferOffsetAlignment;
  info.max_push_constants_size = l.maxPushConstantsSize;
  info.max_compute_shared_memory_size = l.maxComputeSharedMemorySize;
  info.max_compute_workgroup_invocations = l.maxComputeWorkGroupInvocations;
  for (int i = 0; i < 3; ++i) {
    info.max_compute_workgroup_size[i] = l.maxComputeWorkGroupSize[i];
    info.max_compute_workgroup_count[i] = l.maxComputeWorkGroupCount[i];
  }
  info.timestamp_period_ns = l.timestampPeriod;
  info.max_memory_allocation_size = 1ull << 30;  // the spec's guaranteed minimum

  if (props.apiVersion < VK_API_VERSION_1_1) {
    info.unusable_reason = "Vulkan " + versionString(props.apiVersion) + " (1.1 is needed)";
    return info;
  }

  VkPhysicalDeviceSubgroupProperties subgroup{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_PROPERTIES};
  VkPhysicalDeviceMaintenance3Properties maint3{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_3_PROPERTIES};
  VkPhysicalDeviceMaintenance4Properties maint4{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_4_PROPERTIES};
  subgroup.pNext = &maint3;
  if (props.apiVersion >= VK_API_VERSION_1_3) maint3.pNext = &maint4;
  VkPhysicalDeviceProperties2 props2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  props2.pNext = &subgroup;
  vkGetPhysicalDeviceProperties2(device, &props2);
  info.subgroup_size = subgroup.subgroupSize;
  info.max_memory_allocation_size = maint3.maxMemoryAllocationSize;
  if (props.apiVersion >= VK_API_VERSION_1_3) info.max_buffer_size = maint4.maxBufferSize;

  VkPhysicalDevice16BitStorageFeatures storage16{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_16BIT_STORAGE_FEATURES};
  VkPhysicalDeviceShaderFloat16Int8Features f16i8{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_FLOAT16_INT8_FEATURES};
  VkPhysicalDevice8BitStorageFeatures storage8{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_8BIT_STORAGE_FEATURES};
  // The 8-bit and float16/int8 structures are core from Vulkan 1.2 only.
  if (props.apiVersion >= VK_API_VERSION_1_2) {
    storage16.pNext = &f16i8;
    f16i8.pNext = &storage8;
  }
  VkPhysicalDeviceFeatures2 features2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  features2.pNext = &storage16;
  vkGetPhysicalDeviceFeatures2(device, &features2);
  info.shader_int64 = features2.features.shaderInt64;
  info.storage_buffer_16bit = storage16.storageBuffer16BitAccess;
  info.shader_int8 = f16i8.shaderInt8;
  info.shader_float16 = f16i8.shaderFloat16;
  info.storage_buffer_8bit = storage8.storageBuffer8BitAccess;

  VkPhysicalDeviceMemoryProperties mem{};
  vkGetPhysicalDeviceMemoryProperties(device, &mem);
  for (uint32_t h = 0; h < mem.memoryHeapCount; ++h)
    if (mem.memoryHeaps[h].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT)
      info.device_local_bytes = std::max<uint64_t>(info.device_local_bytes, mem.memoryHeaps[h].size);
  const VkMemoryPropertyFlags unified = VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT |
                                        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT |
                                        VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
  if (info.type == VK_PHYSICAL_DEVICE_TYPE_CPU || info.type == VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU)
    for (uint32_t t = 0; t < mem.memoryTypeCount; ++t)
      if ((mem.memoryTypes[t].propertyFlags & unified) == unified &&
          mem.memoryHeaps[mem.memoryTypes[t].heapIndex].size == info.device_local_bytes)
        info.unified_memory = true;

  uint32_t family_count = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(device, &family_count, nullptr);
  std::vector<VkQueueFamilyProperties> families(family_count);
  vkGetPhysicalDeviceQueueFamilyProperties(device, &family_count, families.data());
  for (uint32_t f = 0; f < family_count; ++f) {
    if (!(families[f].queueFlags & VK_QUEUE_COMPUTE_BIT)) continue;
    // Prefer a family with timestamps: every stage reports its device time.
    if (!info.compute_queue_family ||
        (info.timestamp_valid_bits == 0 && families[f].timestampValidBits > 0)) {
      info.compute_queue_family = f;
      info.timestamp_valid_bits = families[f].timestampValidBits;
    }
  }

  const VkSubgroupFeatureFlags needed_ops = VK_SUBGROUP_FEATURE_BASIC_BIT | VK_SUBGROUP_FEATURE_ARITHMETIC_BIT |
                                           VK_SUBGROUP_FEATURE_BALLOT_BIT | VK_SUBGROUP_FEATURE_SHUFFLE_BIT;
  if (!info.compute_queue_family)
    info.unusable_reason = "no compute queue";
  else if (!(subgroup.supportedStages & VK_SHADER_STAGE_COMPUTE_BIT) ||
           (subgroup.supportedOperations & needed_ops) != needed_ops)
    info.unusable_reason = "no subgroup basic/arithmetic/ballot/shuffle operations in compute shaders";
  else if (info.max_compute_shared_memory_size < 16384 || info.max_compute_workgroup_invocations < 256)
    info.unusable_reason = "compute limits too small (needs 16 KiB shared memory, 256 invocations)";
  return info;
}

}  // namespace jaguar
