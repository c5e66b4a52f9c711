#include "runtime/sequence.hpp"

#include <algorithm>

#include "runtime/context.hpp"
#include "runtime/error.hpp"

namespace jaguar {

void accumulateStageTimes(std::vector<StageTime>& total, const std::vector<StageTime>& add) {
  for (const StageTime& t : add) {
    auto it =
        std::find_if(total.begin(), total.end(), [&](const StageTime& s) { return s.label == t.label; });
    if (it == total.end())
      total.push_back(t);
    else
      it->ms += t.ms;
  }
}

using namespace vk;

// ---------------------------------------------------------------------------------------
// BarrierTracker

BarrierTracker::Barrier BarrierTracker::before(const std::vector<Use>& uses) {
  Barrier b;
  for (const Use& u : uses) {
    auto it = state_.find(u.buffer);
    if (it == state_.end()) continue;
    const State& s = it->second;
    if (u.write) {
      if (s.write_stages) {  // write after write: order and make the old write available
        b.src_stages |= s.write_stages;
        b.src_access |= s.write_access;
        b.dst_stages |= u.stage;
        b.dst_access |= u.access;
      }
      if (s.read_stages) {  // write after read: execution order suffices
        b.src_stages |= s.read_stages;
        b.dst_stages |= u.stage;
      }
    } else if (s.write_stages &&
               ((s.visible_stages & u.stage) != u.stage || (s.visible_access & u.access) != u.access)) {
      b.src_stages |= s.write_stages;  // read after write, not yet made visible to this stage
      b.src_access |= s.write_access;
      b.dst_stages |= u.stage;
      b.dst_access |= u.access;
    }
  }
  for (const Use& u : uses)
    if (!u.write) {
      State& s = state_[u.buffer];
      s.read_stages |= u.stage;
      if (b.needed() && (s.write_stages & b.src_stages) == s.write_stages) {
        s.visible_stages |= b.dst_stages;
        s.visible_access |= b.dst_access;
      }
    }
  for (const Use& u : uses)
    if (u.write) state_[u.buffer] = State{u.stage, u.access, 0, 0, 0};
  return b;
}

// ---------------------------------------------------------------------------------------
// Sequence

namespace {
constexpr uint32_t kSetsPerPool = 128;
constexpr uint32_t kDescriptorsPerPool = 1024;
constexpr VkPipelineStageFlags kCompute = VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT;
constexpr VkPipelineStageFlags kTransfer = VK_PIPELINE_STAGE_TRANSFER_BIT;
}  // namespace

Sequence::Sequence(Context& context, uint32_t max_timestamps)
    : context_(context), max_timestamps_(max_timestamps) {
  VkDevice device = context.handle();
  VkCommandPoolCreateInfo pool_info{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pool_info.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pool_info.queueFamilyIndex = context.queueFamily();
  check(vkCreateCommandPool(device, &pool_info, nullptr, &command_pool_), "creating a command pool");
  VkCommandBufferAllocateInfo alloc{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  alloc.commandPool = command_pool_;
  alloc.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  alloc.commandBufferCount = 1;
  check(vkAllocateCommandBuffers(device, &alloc, &commands_), "allocating a command buffer");
  VkFenceCreateInfo fence_info{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  check(vkCreateFence(device, &fence_info, nullptr, &fence_), "creating a fence");
  if (context.device().timestamp_valid_bits > 0 && max_timestamps > 0) createQueryPool(max_timestamps);
}

void Sequence::createQueryPool(uint32_t count) {
  VkDevice device = context_.handle();
  if (query_pool_) vkDestroyQueryPool(device, query_pool_, nullptr);
  query_pool_ = VK_NULL_HANDLE;
  VkQueryPoolCreateInfo q{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
  q.queryType = VK_QUERY_TYPE_TIMESTAMP;
  q.queryCount = count;
  check(vkCreateQueryPool(device, &q, nullptr, &query_pool_), "creating a timestamp query pool");
  max_timestamps_ = count;
}

Sequence::~Sequence() {
  VkDevice device = context_.handle();
  if (phase_ == Phase::Submitted) vkWaitForFences(device, 1, &fence_, VK_TRUE, UINT64_MAX);
  for (VkDescriptorPool p : pools_) vkDestroyDescriptorPool(device, p, nullptr);
  for (VkBufferView v : views_) vkDestroyBufferView(device, v, nullptr);
  if (query_pool_) vkDestroyQueryPool(device, query_pool_, nullptr);
  vkDestroyFence(device, fence_, nullptr);
  vkDestroyCommandPool(device, command_pool_, nullptr);
}

void Sequence::requireRecording(const char* what) const {
  if (phase_ != Phase::Recording)
    throw VulkanError(std::string("Sequence::") + what + " called outside begin()/submit()");
}

void Sequence::begin() {
  if (phase_ == Phase::Submitted) wait();
  if (phase_ == Phase::Recording) throw VulkanError("Sequence::begin called twice without submit()");
  recorded_ = false;
  check(vkResetCommandBuffer(commands_, 0), "resetting a command buffer");
  for (VkDescriptorPool p : pools_) vkResetDescriptorPool(context_.handle(), p, 0);
  pool_in_use_ = 0;
  for (VkBufferView v : views_) vkDestroyBufferView(context_.handle(), v, nullptr);
  views_.clear();
  // Not one-time-submit: resubmit() runs the recording again.
  VkCommandBufferBeginInfo info{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  check(vkBeginCommandBuffer(commands_, &info), "beginning a command buffer");
  // Queries must be reset before every reuse; doing it in the command buffer keeps it
  // ordered with the writes below.
  if (query_pool_) vkCmdResetQueryPool(commands_, query_pool_, 0, max_timestamps_);
  tracker_.reset();
  mark_labels_.clear();
  mark_is_dispatch_.clear();
  wrote_ = false;
  dispatches_ = barriers_ = 0;
  phase_ = Phase::Recording;
}

VkDescriptorPool Sequence::newPool() {
  const VkDescriptorPoolSize sizes[] = {{VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, kDescriptorsPerPool},
                                        {VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER, kDescriptorsPerPool}};
  VkDescriptorPoolCreateInfo info{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  info.maxSets = kSetsPerPool;
  info.poolSizeCount = 2;
  info.pPoolSizes = sizes;
  VkDescriptorPool pool = VK_NULL_HANDLE;
  check(vkCreateDescriptorPool(context_.handle(), &info, nullptr, &pool), "creating a descriptor pool");
  pools_.push_back(pool);
  return pool;
}

VkDescriptorSet Sequence::bind(const Kernel& kernel, std::initializer_list<BufferRange> bindings,
                               std::vector<BarrierTracker::Use>& uses) {
  const KernelDesc& desc = kernel.desc();
  if (bindings.size() != desc.bindings.size())
    throw VulkanError("kernel " + desc.name + " takes " + std::to_string(desc.bindings.size()) +
                      " buffers, " + std::to_string(bindings.size()) + " given");
  const DeviceInfo& dev = context_.device();
  std::vector<VkDescriptorBufferInfo> infos;
  infos.reserve(bindings.size());
  uint32_t i = 0;
  const size_t first_view = views_.size();  // this set's views follow, in binding order
  for (const BufferRange& r : bindings) {
    if (!r.buffer || !*r.buffer)
      throw VulkanError("kernel " + desc.name + ": binding " + std::to_string(i) + " has no buffer");
    const uint64_t bytes = r.bytes();
    if (r.offset + bytes > r.buffer->size())
      throw DeviceLimitError("kernel " + desc.name + ": binding " + std::to_string(i) + " range [" +
                             std::to_string(r.offset) + ", +" + std::to_string(bytes) +
                             ") lies outside buffer '" + r.buffer->name() + "' of " +
                             std::to_string(r.buffer->size()) + " bytes");
    auto requireAligned = [&](uint64_t alignment, const char* limit) {
      if (r.offset % alignment)
        throw DeviceLimitError("kernel " + desc.name + ": binding " + std::to_string(i) + " offset " +
                               std::to_string(r.offset) + " is not a multiple of " + limit + " (" +
                               std::to_string(alignment) + ")");
    };
    const Access a = desc.bindings[i];
    if (const uint32_t texel = texelBytes(a)) {
      if (bytes % texel || bytes / texel > dev.max_texel_buffer_elements)
        throw DeviceLimitError(
            "kernel " + desc.name + ": binding " + std::to_string(i) + " of " + std::to_string(bytes) +
            " bytes (buffer '" + r.buffer->name() + "') is not a whole number of " + std::to_string(texel) +
            "-byte texels within maxTexelBufferElements (" + std::to_string(dev.max_texel_buffer_elements) +
            ") on " + dev.name + "; process the data in chunks");
      requireAligned(dev.min_texel_buffer_offset_alignment, "minTexelBufferOffsetAlignment");
      VkBufferViewCreateInfo view_info{VK_STRUCTURE_TYPE_BUFFER_VIEW_CREATE_INFO};
      view_info.buffer = r.buffer->handle();
      view_info.format = texelFormat(a);
      view_info.offset = r.offset;
      view_info.range = bytes;
      // A range with bits 8-15 clear gets an llvmpipe variant of its own (buffer.cpp): it reads
      // into the buffer's slack instead, which no kernel indexes.
      if (dev.isCpu() && ((bytes >> 8) & 0xff) == 0 &&
          r.offset + bytes + kTexelViewSlack <= r.buffer->vkBytes() &&
          (bytes + kTexelViewSlack) / texel <= dev.max_texel_buffer_elements)
        view_info.range = bytes + kTexelViewSlack;
      VkBufferView view = VK_NULL_HANDLE;
      check(vkCreateBufferView(context_.handle(), &view_info, nullptr, &view),
            "creating a texel view of buffer '" + r.buffer->name() + "'");
      views_.push_back(view);
    } else {
      if (bytes > dev.max_storage_buffer_range)
        throw DeviceLimitError("kernel " + desc.name + ": binding " + std::to_string(i) + " of " +
                               std::to_string(bytes >> 20) + " MiB (buffer '" + r.buffer->name() +
                               "') exceeds maxStorageBufferRange of " +
                               std::to_string(dev.max_storage_buffer_range >> 20) + " MiB on " + dev.name +
                               "; process the data in chunks");
      requireAligned(dev.min_storage_buffer_offset_alignment, "minStorageBufferOffsetAlignment");
    }
    infos.push_back({r.buffer->handle(), r.offset, bytes});
    const bool reads_only = a == Access::Read || texelBytes(a);
    const VkAccessFlags access = reads_only ? VK_ACCESS_SHADER_READ_BIT
                                 : (a == Access::Write)
                                     ? VK_ACCESS_SHADER_WRITE_BIT
                                     : VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT;
    uses.push_back({r.buffer->handle(), kCompute, access, !reads_only});
    ++i;
  }

  VkDescriptorSetLayout layout = kernel.setLayout();
  VkDescriptorSetAllocateInfo alloc{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
  alloc.descriptorSetCount = 1;
  alloc.pSetLayouts = &layout;
  VkDescriptorSet set = VK_NULL_HANDLE;
  for (;;) {
    if (pool_in_use_ == pools_.size()) newPool();
    alloc.descriptorPool = pools_[pool_in_use_];
    VkResult r = vkAllocateDescriptorSets(context_.handle(), &alloc, &set);
    if (r == VK_SUCCESS) break;
    if (r != VK_ERROR_OUT_OF_POOL_MEMORY && r != VK_ERROR_FRAGMENTED_POOL)
      check(r, "allocating a descriptor set for kernel " + desc.name);
    ++pool_in_use_;
  }
  std::vector<VkWriteDescriptorSet> writes(infos.size());
  size_t view = first_view;
  for (uint32_t b = 0; b < infos.size(); ++b) {
    writes[b] = {VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    writes[b].dstSet = set;
    writes[b].dstBinding = b;
    writes[b].descriptorCount = 1;
    writes[b].descriptorType = descriptorType(desc.bindings[b]);
    if (texelBytes(desc.bindings[b]))
      writes[b].pTexelBufferView = &views_[view++];
    else
      writes[b].pBufferInfo = &infos[b];
  }
  if (!writes.empty())
    vkUpdateDescriptorSets(context_.handle(), static_cast<uint32_t>(writes.size()), writes.data(), 0,
                           nullptr);
  return set;
}

void Sequence::record(const BarrierTracker::Barrier& b) {
  if (!b.needed()) return;
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = b.src_access;
  mb.dstAccessMask = b.dst_access;
  vkCmdPipelineBarrier(commands_, b.src_stages, b.dst_stages, 0, 1, &mb, 0, nullptr, 0, nullptr);
  ++barriers_;
}

void Sequence::recordUses(const std::vector<BarrierTracker::Use>& uses) {
  BarrierTracker::Barrier b = tracker_.before(uses);
  if (automatic_barriers_) record(b);
  for (const auto& u : uses) wrote_ |= u.write;
}

void Sequence::pushAndBind(const Kernel& kernel, VkDescriptorSet set, const void* push, uint32_t push_bytes) {
  const KernelDesc& desc = kernel.desc();
  if (push_bytes != desc.push_constant_bytes)
    throw VulkanError("kernel " + desc.name + " takes " + std::to_string(desc.push_constant_bytes) +
                      " bytes of push constants, " + std::to_string(push_bytes) + " given");
  vkCmdBindPipeline(commands_, VK_PIPELINE_BIND_POINT_COMPUTE, kernel.pipeline());
  vkCmdBindDescriptorSets(commands_, VK_PIPELINE_BIND_POINT_COMPUTE, kernel.layout(), 0, 1, &set, 0, nullptr);
  if (push_bytes)
    vkCmdPushConstants(commands_, kernel.layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0, push_bytes, push);
}

void Sequence::dispatch(const Kernel& kernel, std::initializer_list<BufferRange> bindings, Groups g,
                        const void* push, uint32_t push_bytes) {
  requireRecording("dispatch");
  const DeviceInfo& dev = context_.device();
  const uint32_t counts[3] = {g.x, g.y, g.z};
  for (int i = 0; i < 3; ++i)
    if (counts[i] > dev.max_compute_workgroup_count[i])
      throw DeviceLimitError("kernel " + kernel.name() + ": " + std::to_string(counts[i]) +
                             " workgroups along axis " + std::to_string(i) +
                             " exceed maxComputeWorkGroupCount (" +
                             std::to_string(dev.max_compute_workgroup_count[i]) + ")");
  std::vector<BarrierTracker::Use> uses;
  VkDescriptorSet set = bind(kernel, bindings, uses);
  recordUses(uses);
  pushAndBind(kernel, set, push, push_bytes);
  if (g.x && g.y && g.z) vkCmdDispatch(commands_, g.x, g.y, g.z);
  afterDispatch(kernel);
}

void Sequence::dispatchIndirect(const Kernel& kernel, std::initializer_list<BufferRange> bindings,
                                BufferRange args, const void* push, uint32_t push_bytes) {
  requireRecording("dispatchIndirect");
  if (!args.buffer || args.offset % 4 ||
      args.offset + sizeof(VkDispatchIndirectCommand) > args.buffer->size())
    throw VulkanError("kernel " + kernel.name() +
                      ": indirect arguments need 12 bytes at a 4-byte aligned offset inside the buffer");
  std::vector<BarrierTracker::Use> uses;
  VkDescriptorSet set = bind(kernel, bindings, uses);
  uses.push_back({args.buffer->handle(), VK_PIPELINE_STAGE_DRAW_INDIRECT_BIT,
                  VK_ACCESS_INDIRECT_COMMAND_READ_BIT, false});
  recordUses(uses);
  pushAndBind(kernel, set, push, push_bytes);
  vkCmdDispatchIndirect(commands_, args.buffer->handle(), args.offset);
  afterDispatch(kernel);
}

void Sequence::fill(BufferRange r, uint32_t value) {
  requireRecording("fill");
  const uint64_t bytes = r.bytes();
  if (r.offset % 4 || bytes % 4 || r.offset + bytes > r.buffer->size())
    throw VulkanError("fill of buffer '" + r.buffer->name() +
                      "': offset and size must be multiples of 4 inside the buffer");
  recordUses({{r.buffer->handle(), kTransfer, VK_ACCESS_TRANSFER_WRITE_BIT, true}});
  vkCmdFillBuffer(commands_, r.buffer->handle(), r.offset, bytes, value);
}

void Sequence::copy(BufferRange src, BufferRange dst) {
  requireRecording("copy");
  const uint64_t bytes = std::min(src.bytes(), dst.bytes());
  if (src.offset + bytes > src.buffer->size() || dst.offset + bytes > dst.buffer->size())
    throw VulkanError("copy from '" + src.buffer->name() + "' to '" + dst.buffer->name() +
                      "' outside the buffers");
  recordUses({{src.buffer->handle(), kTransfer, VK_ACCESS_TRANSFER_READ_BIT, false},
              {dst.buffer->handle(), kTransfer, VK_ACCESS_TRANSFER_WRITE_BIT, true}});
  VkBufferCopy region{src.offset, dst.offset, bytes};
  vkCmdCopyBuffer(commands_, src.buffer->handle(), dst.buffer->handle(), 1, &region);
}

void Sequence::barrier() {
  requireRecording("barrier");
  BarrierTracker::Barrier b;
  b.src_stages = b.dst_stages = VK_PIPELINE_STAGE_ALL_COMMANDS_BIT;
  b.src_access = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  b.dst_access = VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_READ_BIT |
                 VK_ACCESS_TRANSFER_WRITE_BIT | VK_ACCESS_INDIRECT_COMMAND_READ_BIT;
  record(b);
  tracker_.reset();  // everything before is now ordered before and visible to what follows
}

void Sequence::timestamp(const std::string& label) {
  requireRecording("timestamp");
  mark(label, false);
}

void Sequence::mark(const std::string& label, bool dispatch) {
  if (!query_pool_) return;
  if (mark_labels_.size() >= max_timestamps_)
    throw VulkanError("more than " + std::to_string(max_timestamps_) + " timestamps in one sequence");
  vkCmdWriteTimestamp(commands_, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, query_pool_,
                      static_cast<uint32_t>(mark_labels_.size()));
  mark_labels_.push_back(label);
  mark_is_dispatch_.push_back(dispatch);
}

void Sequence::afterDispatch(const Kernel& kernel) {
  ++dispatches_;
  if (!time_each_) return;
  std::string label = kernel.name() + "(";
  for (size_t i = 0; i < kernel.desc().constants.size(); ++i) {
    if (i) label += ',';
    label += std::to_string(kernel.desc().constants[i]);
  }
  mark(label + ")", true);
}

void Sequence::timeEachDispatch(bool on) {
  if (phase_ == Phase::Recording) throw VulkanError("Sequence::timeEachDispatch called while recording");
  time_each_ = on;
  if (!on || !query_pool_ || max_timestamps_ >= kEachDispatchTimestamps) return;
  if (phase_ == Phase::Submitted) wait();
  createQueryPool(kEachDispatchTimestamps);
  recorded_ = false;  // the recording's resets and writes name the old pool
}

void Sequence::submit() {
  requireRecording("submit");
  if (wrote_) {
    // Make device writes visible to the host: results are read through mapped memory.
    BarrierTracker::Barrier b;
    b.src_stages = VK_PIPELINE_STAGE_ALL_COMMANDS_BIT;
    b.src_access = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
    b.dst_stages = VK_PIPELINE_STAGE_HOST_BIT;
    b.dst_access = VK_ACCESS_HOST_READ_BIT;
    record(b);
  }
  check(vkEndCommandBuffer(commands_), "recording commands");
  recorded_ = true;
  launch();
}

void Sequence::resubmit() {
  if (!canResubmit())
    throw VulkanError(phase_ == Phase::Recording ? "Sequence::resubmit called while recording"
                                                 : "Sequence::resubmit called before any submit()");
  if (phase_ == Phase::Submitted) wait();  // the command buffer must not be pending
  launch();
}

void Sequence::launch() {
  check(vkResetFences(context_.handle(), 1, &fence_), "resetting a fence");
  context_.submit(commands_, fence_);
  phase_ = Phase::Submitted;
}

void Sequence::wait() {
  if (phase_ != Phase::Submitted) throw VulkanError("Sequence::wait called without submit()");
  phase_ = Phase::Idle;
  check(vkWaitForFences(context_.handle(), 1, &fence_, VK_TRUE, UINT64_MAX),
        "waiting for work on " + context_.device().name);
  mark_ns_.clear();
  stage_times_.clear();
  dispatch_times_.clear();
  const uint32_t n = static_cast<uint32_t>(mark_labels_.size());
  if (!query_pool_ || n == 0) return;
  std::vector<uint64_t> ticks(n);
  check(vkGetQueryPoolResults(context_.handle(), query_pool_, 0, n, n * sizeof(uint64_t), ticks.data(),
                              sizeof(uint64_t), VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT),
        "reading timestamps");
  const uint32_t bits = context_.device().timestamp_valid_bits;
  const uint64_t mask = bits >= 64 ? ~0ull : ((1ull << bits) - 1);
  const double period = context_.device().timestamp_period_ns;
  for (uint32_t i = 0; i < n; ++i) {
    const uint64_t delta = ((ticks[i] & mask) - (ticks[0] & mask)) & mask;  // wraps within the valid bits
    mark_ns_.push_back(static_cast<double>(delta) * period);
  }
  // Stage times between timestamp()'s marks only; dispatch times since the mark before.
  int last_stage = -1;
  for (uint32_t i = 0; i < n; ++i) {
    if (mark_is_dispatch_[i]) {
      if (i > 0) dispatch_times_.push_back({mark_labels_[i], (mark_ns_[i] - mark_ns_[i - 1]) * 1e-6});
      continue;
    }
    if (last_stage >= 0)
      stage_times_.push_back({mark_labels_[i], (mark_ns_[i] - mark_ns_[last_stage]) * 1e-6});
    last_stage = static_cast<int>(i);
  }
}

}  // namespace jaguar
