// Errors the runtime raises: each carries a message a user can act on.
#pragma once

#include <stdexcept>
#include <string>

#include "runtime/vk.hpp"

namespace jaguar {

/// Any failure of the Vulkan runtime. what() says what failed and what to do about it.
class VulkanError : public std::runtime_error {
 public:
  explicit VulkanError(const std::string& message, VkResult result = VK_SUCCESS)
      : std::runtime_error(message), result_(result) {}
  /// The Vulkan result behind the error, or VK_SUCCESS when the runtime itself refused.
  VkResult result() const { return result_; }

 private:
  VkResult result_;
};

/// A device or host allocation failed for lack of memory.
class OutOfMemoryError : public VulkanError {
 public:
  using VulkanError::VulkanError;
};

/// A request exceeds a limit of the device (buffer range, workgroup size, push constants...).
class DeviceLimitError : public VulkanError {
 public:
  using VulkanError::VulkanError;
};

/// The symbolic name of a result, e.g. "VK_ERROR_DEVICE_LOST".
const char* resultName(VkResult result);

/// A sentence explaining a result in plain words, with advice where there is any.
std::string describeResult(VkResult result);

/// Throws VulkanError (OutOfMemoryError for the out-of-memory results) when result is an
/// error; `what` names the operation, e.g. "creating the compute pipeline for sift_blur".
void check(VkResult result, const std::string& what);

}  // namespace jaguar
