// The Vulkan instance, the chosen device and its compute queue: what every other runtime
// object is made from.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "runtime/device.hpp"
#include "runtime/kernel.hpp"
#include "runtime/memory.hpp"
#include "runtime/vk.hpp"

namespace jaguar {

class Kernel;

/// The hash preloadKernels identifies SPIR-V by (FNV-1a of its bytes).
uint64_t spirvHash(std::span<const uint32_t> spirv);

/// How a Context is made. Defaults come from the environment so that every program and
/// test honours the same switches.
struct ContextOptions {
  /// Turn on the Khronos validation layer with synchronization validation.
  /// Default: JAGUAR_VK_VALIDATION=1. Requested but not installed is an error.
  bool validation = false;
  /// Device choice: an index or a case-insensitive name substring; empty picks the best
  /// (discrete > integrated > virtual > CPU). Default: JAGUAR_VK_DEVICE.
  std::string device;
  /// The folder where compiled kernels persist between runs, as pipelines-<cache UUID>.bin
  /// (one file per device and driver); empty keeps them in memory only. Default:
  /// JAGUAR_PIPELINE_CACHE, else $XDG_CACHE_HOME/jaguar (or ~/.cache/jaguar);
  /// JAGUAR_PIPELINE_CACHE=off disables persistence.
  std::string pipeline_cache_dir;
  /// A file in place of the folder's (jaguar-server --pipeline-cache): written for one device
  /// and driver; a file written for another, or corrupt, is ignored with a warning.
  std::string pipeline_cache_file;
  /// Where warnings go (an unusable cache file); default: standard error, "jaguar: warning: ...".
  std::function<void(const std::string&)> warn;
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
  /// Thread-safe; different kernels compile concurrently.
  std::shared_ptr<const Kernel> kernel(const KernelDesc& desc);
  /// Pipelines compiled by this context so far (kernels made, not cache hits of kernel()).
  uint64_t pipelinesCreated() const { return pipelines_created_.load(); }
  /// Makes every kernel the pipeline cache file lists (those an earlier run made) at once on
  /// `threads` threads, so that later requests for them find them made. `find_spirv` gives the
  /// SPIR-V with that FNV-1a hash (spirvHash) and word count, or an empty span where there is
  /// none (a shader changed since). Returns the kernels made or found.
  size_t preloadKernels(
      const std::function<std::span<const uint32_t>(uint64_t hash, uint32_t words)>& find_spirv,
      unsigned threads);
  /// Kernels the pipeline cache file listed at start (0 without one).
  size_t listedKernels() const { return manifest_.size(); }

  /// The file compiled kernels persist in ("" when they do not), and what became of it at start.
  const std::string& pipelineCacheFile() const { return pipeline_cache_file_; }
  enum class CacheStart { None, Cold, Loaded, Ignored };
  CacheStart pipelineCacheStart() const { return cache_start_; }
  /// Writes the pipeline cache to its file now (also done at destruction), atomically: a
  /// server calls it once warm, so that a crash later loses nothing. False where it could not
  /// (the reason through the warning callback).
  bool savePipelineCache();

  /// Submits one command buffer; the queue is shared, so submission is serialised.
  void submit(VkCommandBuffer commands, VkFence fence);

 private:
  void loadPipelineCache();
  /// The cache file's kernel list into manifest_; false when malformed.
  bool readManifest(const char* data, uint64_t bytes);
  void warn(const std::string& message) const;
  struct ListedKernel {
    float compile_ms = 0;
    uint64_t spirv_hash = 0;
    uint32_t spirv_words = 0;
    KernelDesc desc;  // its spirv empty until found
  };
  std::vector<ListedKernel> manifest_;

  std::unique_ptr<Instance> instance_;
  DeviceInfo info_;
  VkPhysicalDevice physical_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueue queue_ = VK_NULL_HANDLE;
  std::mutex queue_mutex_;
  std::unique_ptr<MemoryAllocator> memory_;
  VkPipelineCache pipeline_cache_ = VK_NULL_HANDLE;
  uint8_t cache_uuid_[VK_UUID_SIZE] = {};
  std::string pipeline_cache_file_;
  CacheStart cache_start_ = CacheStart::None;
  std::function<void(const std::string&)> warn_;
  std::mutex save_mutex_;
  // One slot per kernel description: the map's lock is held only to find the slot, the
  // slot's while its pipeline compiles, so that kernels compile in parallel.
  struct KernelSlot {
    std::mutex mutex;
    std::shared_ptr<const Kernel> kernel;
  };
  std::mutex kernels_mutex_;
  std::unordered_map<uint64_t, std::shared_ptr<KernelSlot>> kernels_;
  std::atomic<uint64_t> pipelines_created_{0};
};

}  // namespace jaguar
