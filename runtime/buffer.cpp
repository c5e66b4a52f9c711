#include "runtime/buffer.hpp"

#include <algorithm>
#include <utility>

#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

using namespace vk;

Buffer::Buffer(Context& context, uint64_t bytes, MemoryUsage usage, std::string name)
    : context_(&context), size_(bytes), usage_(usage), name_(std::move(name)) {
  if (bytes == 0) throw VulkanError("cannot create the empty buffer '" + name_ + "'");
  const DeviceInfo& dev = context.device();
  auto mib = [](uint64_t b) { return std::to_string((b + (1 << 20) - 1) >> 20) + " MiB"; };
  if (bytes > dev.max_buffer_size)
    throw DeviceLimitError("buffer '" + name_ + "' of " + mib(bytes) + " exceeds maxBufferSize (" +
                           mib(dev.max_buffer_size) + ") on " + dev.name + "; split the data into chunks");
  if (usage == MemoryUsage::Device && bytes > dev.device_local_bytes)
    throw OutOfMemoryError("buffer '" + name_ + "' of " + mib(bytes) + " does not fit in the " +
                           mib(dev.device_local_bytes) + " of device memory on " + dev.name +
                           "; use smaller batches or images");
  VkBufferCreateInfo info{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  info.size = bytes;
  // llvmpipe (lavapipe) compiles a variant of a kernel, at the dispatch that first meets it, for
  // each combination of its texel bindings' buffers being a power of two bytes long or not, and
  // of their views' ranges having bits 8-15 clear or not (they alias a texture's last mip level
  // there): a 512x512 frame would cost seconds of compiling where other sizes cost nothing. On
  // CPU devices every buffer is made 256 bytes longer and never a power of two long, and a
  // texel view whose range has those bits clear reaches 256 bytes further (Sequence).
  if (dev.isCpu()) {
    info.size += kTexelViewSlack;
    while ((info.size & (info.size - 1)) == 0) info.size += 16;
  }
  vk_bytes_ = info.size;
  info.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT |
               VK_BUFFER_USAGE_TRANSFER_DST_BIT | VK_BUFFER_USAGE_INDIRECT_BUFFER_BIT |
               VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT;
  info.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  VkResult r = vkCreateBuffer(context.handle(), &info, nullptr, &buffer_);
  if (r == VK_ERROR_OUT_OF_DEVICE_MEMORY || r == VK_ERROR_OUT_OF_HOST_MEMORY)
    throw OutOfMemoryError(
        "creating buffer '" + name_ + "' of " + std::to_string(bytes >> 20) + " MiB failed: out of memory",
        r);
  check(r, "creating buffer '" + name_ + "'");
  VkMemoryRequirements req{};
  vkGetBufferMemoryRequirements(context.handle(), buffer_, &req);
  try {
    allocation_ = context.memory().allocate(req, usage);
  } catch (const VulkanError& e) {
    vkDestroyBuffer(context.handle(), buffer_, nullptr);
    buffer_ = VK_NULL_HANDLE;
    if (dynamic_cast<const OutOfMemoryError*>(&e))
      throw OutOfMemoryError("buffer '" + name_ + "': " + e.what(), e.result());
    throw DeviceLimitError("buffer '" + name_ + "': " + e.what(), e.result());
  }
  check(vkBindBufferMemory(context.handle(), buffer_, allocation_.memory, allocation_.offset),
        "binding memory to buffer '" + name_ + "'");
}

Buffer::~Buffer() { release(); }

Buffer::Buffer(Buffer&& o) noexcept
    : context_(std::exchange(o.context_, nullptr)),
      buffer_(std::exchange(o.buffer_, VK_NULL_HANDLE)),
      allocation_(std::exchange(o.allocation_, {})),
      size_(std::exchange(o.size_, 0)),
      vk_bytes_(std::exchange(o.vk_bytes_, 0)),
      usage_(o.usage_),
      name_(std::move(o.name_)) {}

Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    release();
    context_ = std::exchange(o.context_, nullptr);
    buffer_ = std::exchange(o.buffer_, VK_NULL_HANDLE);
    allocation_ = std::exchange(o.allocation_, {});
    size_ = std::exchange(o.size_, 0);
    vk_bytes_ = std::exchange(o.vk_bytes_, 0);
    usage_ = o.usage_;
    name_ = std::move(o.name_);
  }
  return *this;
}

void Buffer::release() {
  if (!context_) return;
  if (buffer_) vkDestroyBuffer(context_->handle(), buffer_, nullptr);
  context_->memory().free(allocation_);
  buffer_ = VK_NULL_HANDLE;
  allocation_ = {};
  context_ = nullptr;
}

namespace {
void checkRange(const Buffer& b, uint64_t bytes, uint64_t offset, const char* what) {
  if (offset + bytes > b.size())
    throw DeviceLimitError(std::string(what) + " of " + std::to_string(bytes) + " bytes at offset " +
                           std::to_string(offset) + " exceeds buffer '" + b.name() + "' of " +
                           std::to_string(b.size()) + " bytes");
}
}  // namespace

void upload(Context& context, const Buffer& dst, const void* data, uint64_t bytes, uint64_t offset) {
  checkRange(dst, bytes, offset, "an upload");
  if (bytes == 0) return;
  if (dst.mapped()) {
    std::memcpy(static_cast<char*>(dst.mapped()) + offset, data, bytes);
    return;
  }
  Buffer staging(context, bytes, MemoryUsage::Upload, "upload staging");
  std::memcpy(staging.mapped(), data, bytes);
  Sequence seq(context);
  seq.begin();
  seq.copy(staging, BufferRange(dst, offset, bytes));
  seq.eval();
}

void download(Context& context, const Buffer& src, void* data, uint64_t bytes, uint64_t offset) {
  checkRange(src, bytes, offset, "a download");
  if (bytes == 0) return;
  if (src.mapped()) {
    std::memcpy(data, static_cast<const char*>(src.mapped()) + offset, bytes);
    return;
  }
  Buffer readback(context, bytes, MemoryUsage::Readback, "readback staging");
  Sequence seq(context);
  seq.begin();
  seq.copy(BufferRange(src, offset, bytes), readback);
  seq.eval();
  std::memcpy(data, readback.mapped(), bytes);
}

void ensureCapacity(Context& context, Buffer& buffer, uint64_t bytes, const char* name) {
  if (buffer && buffer.size() >= bytes) return;
  const uint64_t grown = buffer ? std::max(bytes, buffer.size() + buffer.size() / 2) : bytes;
  buffer = Buffer();  // free first: the new one may need the memory
  buffer = Buffer(context, std::max<uint64_t>((grown + 255) / 256 * 256, 256), MemoryUsage::Device, name);
}

}  // namespace jaguar
