// Buffers: storage for kernels, staging for uploads and readbacks.
#pragma once

#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "runtime/memory.hpp"
#include "runtime/vk.hpp"

namespace jaguar {

class Context;

/// Bytes past size() that a Buffer on a CPU device keeps for texel views (buffer.cpp).
inline constexpr uint64_t kTexelViewSlack = 256;

/// A VkBuffer and its memory. Move-only; frees itself. Usable as storage buffer, indirect
/// argument buffer and copy source/destination.
class Buffer {
 public:
  Buffer() = default;
  /// Throws OutOfMemoryError or DeviceLimitError with the sizes involved.
  Buffer(Context& context, uint64_t bytes, MemoryUsage usage = MemoryUsage::Device,
         std::string name = "buffer");
  ~Buffer();
  Buffer(Buffer&& other) noexcept;
  Buffer& operator=(Buffer&& other) noexcept;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  VkBuffer handle() const { return buffer_; }
  uint64_t size() const { return size_; }
  /// Bytes of the VkBuffer: size(), and on CPU devices a little more (buffer.cpp: llvmpipe's
  /// shader variants), which a texel view may reach into.
  uint64_t vkBytes() const { return vk_bytes_; }
  MemoryUsage usage() const { return usage_; }
  const std::string& name() const { return name_; }
  explicit operator bool() const { return buffer_ != VK_NULL_HANDLE; }

  /// Host pointer to the contents, or null when the memory is device-only.
  void* mapped() const { return allocation_.mapped; }
  template <class T>
  std::span<T> mappedAs() const {
    return {static_cast<T*>(allocation_.mapped), allocation_.mapped ? size_ / sizeof(T) : 0};
  }

 private:
  void release();
  Context* context_ = nullptr;
  VkBuffer buffer_ = VK_NULL_HANDLE;
  Allocation allocation_;
  uint64_t size_ = 0, vk_bytes_ = 0;
  MemoryUsage usage_ = MemoryUsage::Device;
  std::string name_;
};

/// A part of a buffer, as bound to a kernel or copied. size 0 means "to the end".
/// Makes `buffer` a device buffer of at least `bytes` (rounded up to 256): kept when big enough,
/// else replaced by one at least half again as large, so that a slowly growing input does not
/// reallocate every call. For buffers reused across calls; contents are not kept.
void ensureCapacity(Context& context, Buffer& buffer, uint64_t bytes, const char* name);

struct BufferRange {
  const Buffer* buffer = nullptr;
  uint64_t offset = 0;
  uint64_t size = 0;

  BufferRange() = default;
  BufferRange(const Buffer& b) : buffer(&b) {}  // NOLINT(google-explicit-constructor)
  BufferRange(const Buffer& b, uint64_t off, uint64_t bytes) : buffer(&b), offset(off), size(bytes) {}
  uint64_t bytes() const { return size ? size : buffer->size() - offset; }
};

/// Copies host data into a buffer: directly when it is mapped, else through a staging
/// buffer and a one-off submission. Blocks until done; the device must not be using it.
void upload(Context& context, const Buffer& dst, const void* data, uint64_t bytes, uint64_t offset = 0);

/// Copies a buffer's bytes to the host (through a readback buffer when not mapped). Blocks.
void download(Context& context, const Buffer& src, void* data, uint64_t bytes, uint64_t offset = 0);

template <class T>
void upload(Context& context, const Buffer& dst, std::span<const T> data, uint64_t offset = 0) {
  static_assert(std::is_trivially_copyable_v<T>);
  upload(context, dst, data.data(), data.size_bytes(), offset);
}

template <class T>
std::vector<T> download(Context& context, const Buffer& src, size_t count, uint64_t offset = 0) {
  static_assert(std::is_trivially_copyable_v<T>);
  std::vector<T> out(count);
  download(context, src, out.data(), count * sizeof(T), offset);
  return out;
}

}  // namespace jaguar
