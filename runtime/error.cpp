#include "runtime/error.hpp"

namespace jaguar {

const char* resultName(VkResult result) {
  switch (result) {
#define JAGUAR_CASE(r) \
  case r:              \
    return #r;
    JAGUAR_CASE(VK_SUCCESS)
    JAGUAR_CASE(VK_NOT_READY)
    JAGUAR_CASE(VK_TIMEOUT)
    JAGUAR_CASE(VK_INCOMPLETE)
    JAGUAR_CASE(VK_ERROR_OUT_OF_HOST_MEMORY)
    JAGUAR_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY)
    JAGUAR_CASE(VK_ERROR_INITIALIZATION_FAILED)
    JAGUAR_CASE(VK_ERROR_DEVICE_LOST)
    JAGUAR_CASE(VK_ERROR_MEMORY_MAP_FAILED)
    JAGUAR_CASE(VK_ERROR_LAYER_NOT_PRESENT)
    JAGUAR_CASE(VK_ERROR_EXTENSION_NOT_PRESENT)
    JAGUAR_CASE(VK_ERROR_FEATURE_NOT_PRESENT)
    JAGUAR_CASE(VK_ERROR_INCOMPATIBLE_DRIVER)
    JAGUAR_CASE(VK_ERROR_TOO_MANY_OBJECTS)
    JAGUAR_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED)
    JAGUAR_CASE(VK_ERROR_FRAGMENTED_POOL)
    JAGUAR_CASE(VK_ERROR_OUT_OF_POOL_MEMORY)
    JAGUAR_CASE(VK_ERROR_INVALID_EXTERNAL_HANDLE)
    JAGUAR_CASE(VK_ERROR_FRAGMENTATION)
    JAGUAR_CASE(VK_ERROR_INVALID_SHADER_NV)
    JAGUAR_CASE(VK_PIPELINE_COMPILE_REQUIRED)
#undef JAGUAR_CASE
    default:
      return "VK_ERROR_UNKNOWN";
  }
}

std::string describeResult(VkResult result) {
  switch (result) {
    case VK_ERROR_OUT_OF_HOST_MEMORY:
      return "the driver ran out of host memory";
    case VK_ERROR_OUT_OF_DEVICE_MEMORY:
      return "the device ran out of memory; use smaller batches or images, or free other "
             "GPU work";
    case VK_ERROR_DEVICE_LOST:
      return "the device was lost (driver crash, GPU reset or a shader that ran too long); "
             "restart the process";
    case VK_ERROR_INITIALIZATION_FAILED:
      return "the driver failed to initialise; check that the GPU driver is installed "
             "(mesa-vulkan-drivers for the CPU driver) or use the CPU backend (--backend cpu, in the "
             "programs that have it)";
    case VK_ERROR_INCOMPATIBLE_DRIVER:
      return "no compatible Vulkan driver; install mesa-vulkan-drivers (CPU driver) or "
             "your GPU vendor's Vulkan driver, or use the CPU backend (--backend cpu, in the programs that "
             "have it)";
    case VK_ERROR_LAYER_NOT_PRESENT:
      return "a requested layer is not installed (the validation layer is in the Debian "
             "package vulkan-validationlayers)";
    case VK_ERROR_EXTENSION_NOT_PRESENT:
      return "a required extension is not supported by this driver";
    case VK_ERROR_FEATURE_NOT_PRESENT:
      return "a required device feature is not supported by this driver";
    case VK_ERROR_TOO_MANY_OBJECTS:
      return "the driver refused to create more objects of this kind";
    case VK_ERROR_MEMORY_MAP_FAILED:
      return "mapping device memory into the process failed";
    case VK_ERROR_OUT_OF_POOL_MEMORY:
    case VK_ERROR_FRAGMENTED_POOL:
      return "a descriptor pool is exhausted (too many dispatches in one batch)";
    case VK_TIMEOUT:
      return "the device did not finish in time";
    default:
      return "unexpected Vulkan error";
  }
}

void check(VkResult result, const std::string& what) {
  if (result >= 0) return;  // success and the non-error status codes
  std::string message = what + " failed: " + describeResult(result) + " (" + resultName(result) + ")";
  if (result == VK_ERROR_OUT_OF_DEVICE_MEMORY || result == VK_ERROR_OUT_OF_HOST_MEMORY)
    throw OutOfMemoryError(message, result);
  throw VulkanError(message, result);
}

}  // namespace jaguar
