#include "runtime/kernel.hpp"

#include <algorithm>
#include <chrono>

#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "runtime/spirv_layout.hpp"

namespace jaguar {

using namespace vk;

namespace {
// FNV-1a, 64 bit: cheap, stable, good enough to key a handful of pipelines.
struct Fnv {
  uint64_t h = 1469598103934665603ull;
  void add(const void* data, size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  }
  template <class T>
  void add(const T& v) {
    add(&v, sizeof(v));
  }
};
}  // namespace

uint64_t KernelDesc::hash() const {
  Fnv f;
  f.add(spirv.data(), spirv.size_bytes());
  for (Access a : bindings) f.add(a);
  f.add(push_constant_bytes);
  f.add(local_size);
  f.add(constants.size());
  for (uint32_t c : constants) f.add(c);
  return f.h;
}

Kernel::Kernel(Context& context, const KernelDesc& desc)
    : device_(context.handle()), max_groups_x_(context.device().max_compute_workgroup_count[0]), desc_(desc) {
  const DeviceInfo& dev = context.device();
  const auto& ls = desc.local_size;
  const uint64_t invocations = uint64_t(ls[0]) * ls[1] * ls[2];
  for (int i = 0; i < 3; ++i)
    if (ls[i] == 0 || ls[i] > dev.max_compute_workgroup_size[i])
      throw DeviceLimitError("kernel " + desc.name + ": workgroup size " + std::to_string(ls[i]) +
                             " along axis " + std::to_string(i) + " is outside 1.." +
                             std::to_string(dev.max_compute_workgroup_size[i]) + " on " + dev.name);
  if (invocations > dev.max_compute_workgroup_invocations)
    throw DeviceLimitError("kernel " + desc.name + ": workgroup of " + std::to_string(invocations) +
                           " invocations exceeds maxComputeWorkGroupInvocations (" +
                           std::to_string(dev.max_compute_workgroup_invocations) + ") on " + dev.name);
  if (desc.push_constant_bytes > dev.max_push_constants_size || desc.push_constant_bytes % 4)
    throw DeviceLimitError("kernel " + desc.name + ": " + std::to_string(desc.push_constant_bytes) +
                           " bytes of push constants (a multiple of 4, at most " +
                           std::to_string(dev.max_push_constants_size) + " on " + dev.name + ")");
  if (desc.spirv.empty()) throw VulkanError("kernel " + desc.name + ": no SPIR-V");
  // The description against what the shader declares: each binding's kind, and room for its
  // push constants.
  const SpirvLayout layout = readSpirvLayout(desc.spirv);
  const size_t n = std::max(layout.bindings.size(), desc.bindings.size());
  for (size_t i = 0; i < n; ++i) {
    const SpirvLayout::Binding declared =
        i < layout.bindings.size() ? layout.bindings[i] : SpirvLayout::Binding::None;
    const SpirvLayout::Binding described = i >= desc.bindings.size() ? SpirvLayout::Binding::None
                                           : texelBytes(desc.bindings[i])
                                               ? SpirvLayout::Binding::TexelBuffer
                                               : SpirvLayout::Binding::StorageBuffer;
    if (declared != described)
      throw VulkanError("kernel " + desc.name + ": binding " + std::to_string(i) + ": its shader declares " +
                        bindingKindName(declared) + ", the description (KernelDesc::bindings) " +
                        bindingKindName(described));
  }
  if (layout.push_constant_bytes > desc.push_constant_bytes)
    throw VulkanError("kernel " + desc.name + ": its shader's push constants span " +
                      std::to_string(layout.push_constant_bytes) + " bytes, the description gives " +
                      std::to_string(desc.push_constant_bytes) + " (KernelDesc::push_constant_bytes)");

  std::vector<VkDescriptorSetLayoutBinding> bindings(desc.bindings.size());
  for (uint32_t i = 0; i < bindings.size(); ++i) {
    bindings[i].binding = i;
    bindings[i].descriptorType = descriptorType(desc.bindings[i]);
    bindings[i].descriptorCount = 1;
    bindings[i].stageFlags = VK_SHADER_STAGE_COMPUTE_BIT;
  }
  VkDescriptorSetLayoutCreateInfo set_info{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  set_info.bindingCount = static_cast<uint32_t>(bindings.size());
  set_info.pBindings = bindings.data();
  check(vkCreateDescriptorSetLayout(device_, &set_info, nullptr, &set_layout_),
        "creating the descriptor layout of kernel " + desc.name);

  VkPushConstantRange push{VK_SHADER_STAGE_COMPUTE_BIT, 0, desc.push_constant_bytes};
  VkPipelineLayoutCreateInfo layout_info{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  layout_info.setLayoutCount = 1;
  layout_info.pSetLayouts = &set_layout_;
  layout_info.pushConstantRangeCount = desc.push_constant_bytes ? 1 : 0;
  layout_info.pPushConstantRanges = &push;
  check(vkCreatePipelineLayout(device_, &layout_info, nullptr, &layout_),
        "creating the pipeline layout of kernel " + desc.name);

  VkShaderModuleCreateInfo module_info{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  module_info.codeSize = desc.spirv.size_bytes();
  module_info.pCode = desc.spirv.data();
  VkShaderModule module = VK_NULL_HANDLE;
  check(vkCreateShaderModule(device_, &module_info, nullptr, &module),
        "loading the SPIR-V of kernel " + desc.name);

  std::vector<uint32_t> values(ls.begin(), ls.end());
  values.insert(values.end(), desc.constants.begin(), desc.constants.end());
  std::vector<VkSpecializationMapEntry> entries(values.size());
  for (uint32_t i = 0; i < entries.size(); ++i) entries[i] = {i, i * 4u, 4};
  VkSpecializationInfo spec{};
  spec.mapEntryCount = static_cast<uint32_t>(entries.size());
  spec.pMapEntries = entries.data();
  spec.dataSize = values.size() * 4;
  spec.pData = values.data();

  VkComputePipelineCreateInfo info{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  info.stage.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO;
  info.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  info.stage.module = module;
  info.stage.pName = "main";
  info.stage.pSpecializationInfo = &spec;
  info.layout = layout_;
  const auto t0 = std::chrono::steady_clock::now();
  VkResult r = vkCreateComputePipelines(device_, context.pipelineCache(), 1, &info, nullptr, &pipeline_);
  compile_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  vkDestroyShaderModule(device_, module, nullptr);
  check(r, "compiling the compute pipeline of kernel " + desc.name);
}

Kernel::~Kernel() {
  if (pipeline_) vkDestroyPipeline(device_, pipeline_, nullptr);
  if (layout_) vkDestroyPipelineLayout(device_, layout_, nullptr);
  if (set_layout_) vkDestroyDescriptorSetLayout(device_, set_layout_, nullptr);
}

namespace {
uint64_t groupCount(const KernelDesc& d, uint64_t items, uint32_t per_invocation) {
  const uint64_t per_group =
      uint64_t(d.local_size[0]) * d.local_size[1] * d.local_size[2] * std::max<uint32_t>(per_invocation, 1);
  return (items + per_group - 1) / per_group;
}
}  // namespace

uint32_t Kernel::groupsFor(uint64_t items, uint32_t per_invocation) const {
  return static_cast<uint32_t>(groupCount(desc_, items, per_invocation));
}

Groups Kernel::gridFor(uint64_t items, uint32_t per_invocation) const {
  const uint64_t groups = std::max<uint64_t>(1, groupCount(desc_, items, per_invocation));
  if (groups <= max_groups_x_) return {static_cast<uint32_t>(groups), 1, 1};
  const uint64_t rows = (groups + max_groups_x_ - 1) / max_groups_x_;
  return {static_cast<uint32_t>((groups + rows - 1) / rows), static_cast<uint32_t>(rows), 1};
}

}  // namespace jaguar
