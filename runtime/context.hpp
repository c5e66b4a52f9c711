// The Vulkan instance, the chosen device and its compute queue: what every other runtime
// object is made from.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "runtime/device.hpp"
#include "runtime/memory.hpp"
#include "runtime/vk.hpp"

namespace jaguar {

class Kernel;
struct KernelDesc;

/// How a Context is made. Defaults come from the environment so that every program and
/// test honours the same switches.
struct ContextOptions {
  /// Turn on the Khronos validation layer with synchronization validation.
  /// Default: JAGUAR_VK_VALIDATION=1. Requested but not installed is an error.
  bool validation = false;
  /// Device choice: an index or a case-insensitive name substring; empty picks the best
  /// (discrete > integrated > virtual > CPU). Default: JAGUAR_VK_DEVICE.
  std::string device;
  /// Where the driver's pipeline cache persists between runs; empty keeps it in memory only.
  /// Default: JAGUAR_PIPELINE_CACHE, else $XDG_CACHE_HOME/jaguar (or ~/.cache/jaguar);
  /// JAGUAR_PIPELINE_CACHE=off disables persistence.
  std::string pipeline_cache_dir;
  /// Size of the memory blocks buffers are suballocated from.
  uint64_t memory_block_bytes = 64ull << 20;

  /// The options the environment asks for.
  static ContextOptions fromEnvironment();
};

/// Collects validation-layer messages (warnings and errors). Shared with the debug callback.
class ValidationLog {
 public:
  void add(std::string message);
  size_t count() const;
  std::vector<std::string> messages() const;
  void clear();

 private:
  mutable std::mutex mutex_;
  std::vector<std::string> messages_;
};

/// A Vulkan instance (with the debug messenger when validating). Enumerating devices needs
/// only this, which is what `jaguar-info` uses.
class Instance {
 public:
  explicit Instance(bool validation);
  ~Instance();
  Instance(const Instance&) = delete;
  Instance& operator=(const Instance&) = delete;

  VkInstance handle() const { return instance_; }
  bool validation() const { return validation_; }
  std::vector<VkPhysicalDevice> physicalDevices() const;
  std::vector<DeviceInfo> devices() const;
  ValidationLog& validationLog() { return *log_; }
  /// The Vulkan version used (at most 1.3) and the loader's own.
  uint32_t apiVersion() const { return api_version_; }
  uint32_t loaderVersion() const { return loader_version_; }

 private:
  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  // Extension entry points belong to the instance they were looked up on.
  PFN_vkDestroyDebugUtilsMessengerEXT destroy_messenger_ = nullptr;
  bool validation_;
  uint32_t api_version_ = VK_API_VERSION_1_1;
  uint32_t loader_version_ = VK_API_VERSION_1_1;
  std::unique_ptr<ValidationLog> log_;
};

/// Owns the device, its compute queue, memory, the pipeline cache and the kernels made on
/// it. Thread-safe where marked; one per process is the normal case.
class Context {
 public:
  explicit Context(const ContextOptions& options = ContextOptions::fromEnvironment());
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  const DeviceInfo& device() const { return info_; }
  VkDevice handle() const { return device_; }
  VkPhysicalDevice physical() const { return physical_; }
  uint32_t queueFamily() const { return *info_.compute_queue_family; }
  MemoryAllocator& memory() { return *memory_; }
  VkPipelineCache pipelineCache() const { return pipeline_cache_; }

  bool validation() const { return instance_->validation(); }
  /// Validation messages since creation (or the last clear). Empty without validation.
  ValidationLog& validationLog() { return instance_->validationLog(); }

  /// The kernel for a description, made once and cached by (SPIR-V, layout, constants).
  /// Thread-safe.
  std::shared_ptr<const Kernel> kernel(const KernelDesc& desc);

  /// Submits one command buffer; the queue is shared, so submission is serialised.
  void submit(VkCommandBuffer commands, VkFence fence);

 private:
  void loadPipelineCache();
  void savePipelineCache();

  std::unique_ptr<Instance> instance_;
  DeviceInfo info_;
  VkPhysicalDevice physical_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueue queue_ = VK_NULL_HANDLE;
  std::mutex queue_mutex_;
  std::unique_ptr<MemoryAllocator> memory_;
  VkPipelineCache pipeline_cache_ = VK_NULL_HANDLE;
  std::string pipeline_cache_file_;
  std::mutex kernels_mutex_;
  std::unordered_map<uint64_t, std::shared_ptr<const Kernel>> kernels_;
};

}  // namespace jaguar
