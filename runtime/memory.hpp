// Device memory in blocks: few vkAllocateMemory calls, many buffers suballocated from them.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "runtime/vk.hpp"

namespace jaguar {

/// First-fit allocator of [0, capacity) ranges with coalescing on free. Pure bookkeeping:
/// it knows nothing of Vulkan, so it is tested on its own.
class RangeAllocator {
 public:
  explicit RangeAllocator(uint64_t capacity);
  /// Offset of a free, `alignment`-aligned range of `size` bytes, or nullopt if none fits.
  std::optional<uint64_t> allocate(uint64_t size, uint64_t alignment);
  /// Returns a range given by allocate(); neighbours merge.
  void free(uint64_t offset, uint64_t size);
  uint64_t capacity() const { return capacity_; }
  uint64_t used() const { return used_; }
  bool empty() const { return used_ == 0; }

 private:
  uint64_t capacity_;
  uint64_t used_ = 0;
  std::map<uint64_t, uint64_t> free_;  ///< offset -> size of each free range
};

/// Where a buffer's memory lives and who touches it.
enum class MemoryUsage {
  Device,    ///< read and written by kernels; host-mapped too where memory is unified
  Upload,    ///< written by the host, read by the device (staging)
  Readback,  ///< written by the device, read by the host (host-cached where possible)
};

struct MemoryBlock;

/// A suballocation. `mapped` is non-null when the memory is host-visible.
struct Allocation {
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkDeviceSize offset = 0;
  VkDeviceSize size = 0;
  void* mapped = nullptr;
  MemoryBlock* block = nullptr;  ///< owning block; null for none
};

/// Hands out memory for buffers from blocks of one memory type each; a request larger
/// than half a block gets a dedicated allocation. Thread-safe.
class MemoryAllocator {
 public:
  MemoryAllocator(VkDevice device, VkPhysicalDevice physical, bool unified,
                  VkDeviceSize block_size = 64ull << 20);
  ~MemoryAllocator();
  MemoryAllocator(const MemoryAllocator&) = delete;
  MemoryAllocator& operator=(const MemoryAllocator&) = delete;

  /// Throws OutOfMemoryError (with the heap's size) or DeviceLimitError.
  Allocation allocate(const VkMemoryRequirements& requirements, MemoryUsage usage);
  void free(const Allocation& allocation);

  /// Live vkAllocateMemory objects, for tests and diagnostics.
  size_t deviceMemoryObjects() const;

 private:
  uint32_t chooseType(uint32_t type_bits, MemoryUsage usage) const;
  VkDeviceMemory allocateMemory(uint32_t type, VkDeviceSize size, void** mapped);

  VkDevice device_;
  VkPhysicalDeviceMemoryProperties properties_{};
  VkDeviceSize max_allocation_ = 0;
  bool unified_;
  VkDeviceSize block_size_;
  mutable std::mutex mutex_;
  std::vector<std::unique_ptr<MemoryBlock>> blocks_;
  size_t dedicated_ = 0;
};

}  // namespace jaguar
