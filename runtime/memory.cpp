#include "runtime/memory.hpp"

#include <algorithm>
#include <string>

#include "runtime/error.hpp"

namespace jaguar {

using namespace vk;

RangeAllocator::RangeAllocator(uint64_t capacity) : capacity_(capacity) {
  if (capacity > 0) free_[0] = capacity;
}

std::optional<uint64_t> RangeAllocator::allocate(uint64_t size, uint64_t alignment) {
  if (size == 0) size = 1;
  if (alignment == 0) alignment = 1;
  for (auto it = free_.begin(); it != free_.end(); ++it) {
    const uint64_t start = it->first, length = it->second;
    const uint64_t aligned = (start + alignment - 1) / alignment * alignment;
    if (aligned + size > start + length) continue;
    free_.erase(it);
    if (aligned > start) free_[start] = aligned - start;
    if (aligned + size < start + length) free_[aligned + size] = start + length - aligned - size;
    used_ += size;
    return aligned;
  }
  return std::nullopt;
}

void RangeAllocator::free(uint64_t offset, uint64_t size) {
  if (size == 0) size = 1;
  used_ -= size;
  auto next = free_.lower_bound(offset);
  if (next != free_.end() && offset + size == next->first) {
    size += next->second;
    next = free_.erase(next);
  }
  if (next != free_.begin()) {
    auto prev = std::prev(next);
    if (prev->first + prev->second == offset) {
      prev->second += size;
      return;
    }
  }
  free_[offset] = size;
}

struct MemoryBlock {
  VkDeviceMemory memory = VK_NULL_HANDLE;
  uint32_t type = 0;
  void* mapped = nullptr;
  RangeAllocator ranges;
  explicit MemoryBlock(VkDeviceSize size) : ranges(size) {}
};

MemoryAllocator::MemoryAllocator(VkDevice device, VkPhysicalDevice physical, bool unified,
                                 VkDeviceSize block_size)
    : device_(device), unified_(unified), block_size_(block_size) {
  vkGetPhysicalDeviceMemoryProperties(physical, &properties_);
  VkPhysicalDeviceMaintenance3Properties maint3{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_3_PROPERTIES};
  VkPhysicalDeviceProperties2 props2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  props2.pNext = &maint3;
  vkGetPhysicalDeviceProperties2(physical, &props2);
  max_allocation_ = maint3.maxMemoryAllocationSize;
}

MemoryAllocator::~MemoryAllocator() {
  for (auto& b : blocks_) vkFreeMemory(device_, b->memory, nullptr);
}

uint32_t MemoryAllocator::chooseType(uint32_t type_bits, MemoryUsage usage) const {
  using F = VkMemoryPropertyFlags;
  const F local = VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
  const F host = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
  const F cached = VK_MEMORY_PROPERTY_HOST_CACHED_BIT;
  // Preference lists: the first flag set a permitted type has wins.
  std::vector<F> wanted;
  switch (usage) {
    case MemoryUsage::Device:
      wanted = unified_ ? std::vector<F>{local | host} : std::vector<F>{local};
      break;
    case MemoryUsage::Upload:
      wanted = {host};
      break;
    case MemoryUsage::Readback:
      wanted = {host | cached, host};
      break;
  }
  for (F flags : wanted)
    for (uint32_t t = 0; t < properties_.memoryTypeCount; ++t)
      if ((type_bits & (1u << t)) && (properties_.memoryTypes[t].propertyFlags & flags) == flags) return t;
  throw VulkanError("no memory type of this device suits the buffer (usage " +
                    std::to_string(static_cast<int>(usage)) + ")");
}

VkDeviceMemory MemoryAllocator::allocateMemory(uint32_t type, VkDeviceSize size, void** mapped) {
  const VkMemoryHeap& heap = properties_.memoryHeaps[properties_.memoryTypes[type].heapIndex];
  auto mib = [](VkDeviceSize b) { return std::to_string((b + (1 << 20) - 1) >> 20) + " MiB"; };
  if (size > heap.size)
    throw OutOfMemoryError("a buffer of " + mib(size) + " does not fit in the device's memory heap of " +
                           mib(heap.size) + "; use smaller batches or images");
  if (size > max_allocation_)
    throw DeviceLimitError("a buffer of " + mib(size) + " exceeds the device's maxMemoryAllocationSize of " +
                           mib(max_allocation_) + "; split the data into chunks");
  VkMemoryAllocateInfo info{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  info.allocationSize = size;
  info.memoryTypeIndex = type;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkResult r = vkAllocateMemory(device_, &info, nullptr, &memory);
  if (r == VK_ERROR_OUT_OF_DEVICE_MEMORY || r == VK_ERROR_OUT_OF_HOST_MEMORY)
    throw OutOfMemoryError("allocating " + mib(size) + " of device memory (heap of " + mib(heap.size) +
                               ") failed: the device is out of memory; use smaller batches or "
                               "images, or stop other GPU work (" +
                               resultName(r) + ")",
                           r);
  check(r, "allocating " + mib(size) + " of device memory");
  *mapped = nullptr;
  if (properties_.memoryTypes[type].propertyFlags & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) {
    r = vkMapMemory(device_, memory, 0, VK_WHOLE_SIZE, 0, mapped);
    if (r != VK_SUCCESS) vkFreeMemory(device_, memory, nullptr);
    check(r, "mapping device memory");
  }
  return memory;
}

Allocation MemoryAllocator::allocate(const VkMemoryRequirements& req, MemoryUsage usage) {
  const uint32_t type = chooseType(req.memoryTypeBits, usage);
  std::lock_guard lock(mutex_);
  Allocation a;
  a.size = req.size;
  if (req.size > block_size_ / 2) {
    a.memory = allocateMemory(type, req.size, &a.mapped);
    ++dedicated_;
    return a;
  }
  for (auto& b : blocks_) {
    if (b->type != type) continue;
    if (auto offset = b->ranges.allocate(req.size, req.alignment)) {
      a.memory = b->memory;
      a.offset = *offset;
      a.block = b.get();
      a.mapped = b->mapped ? static_cast<char*>(b->mapped) + *offset : nullptr;
      return a;
    }
  }
  const VkDeviceSize heap = properties_.memoryHeaps[properties_.memoryTypes[type].heapIndex].size;
  auto block = std::make_unique<MemoryBlock>(std::min(block_size_, heap));
  block->type = type;
  block->memory = allocateMemory(type, block->ranges.capacity(), &block->mapped);
  const uint64_t offset = *block->ranges.allocate(req.size, req.alignment);
  a.memory = block->memory;
  a.offset = offset;
  a.block = block.get();
  a.mapped = block->mapped ? static_cast<char*>(block->mapped) + offset : nullptr;
  blocks_.push_back(std::move(block));
  return a;
}

void MemoryAllocator::free(const Allocation& a) {
  if (a.memory == VK_NULL_HANDLE) return;
  std::lock_guard lock(mutex_);
  if (!a.block) {
    vkFreeMemory(device_, a.memory, nullptr);  // unmaps implicitly
    --dedicated_;
    return;
  }
  a.block->ranges.free(a.offset, a.size);
  // Blocks are kept once made: a server allocates the same buffers again for each batch.
}

size_t MemoryAllocator::deviceMemoryObjects() const {
  std::lock_guard lock(mutex_);
  return blocks_.size() + dedicated_;
}

}  // namespace jaguar
