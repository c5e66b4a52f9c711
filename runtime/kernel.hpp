// A compute kernel: SPIR-V + descriptor layout + specialization constants -> a pipeline.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "runtime/vk.hpp"

namespace jaguar {

class Context;

/// a / b rounded up (workgroups for items, chunks for rows).
inline uint64_t ceilDiv(uint64_t a, uint64_t b) { return (a + b - 1) / b; }

/// Workgroup counts of a dispatch.
struct Groups {
  uint32_t x = 1, y = 1, z = 1;
};

/// How a kernel uses a buffer binding; the sequence derives barriers from it. Read, Write
/// and ReadWrite bind a storage buffer. Texels binds the range read-only as a uniform texel
/// buffer of 32-bit uints (VK_FORMAT_R32_UINT; in GLSL a `usamplerBuffer` read with
/// texelFetch(...).x), Texels2 of uint pairs (VK_FORMAT_R32G32_UINT, texelFetch(...).xy),
/// Texels4 of uint quadruples (VK_FORMAT_R32G32B32A32_UINT, texelFetch(...)):
/// CPU drivers fetch texels with vector gathers, where llvmpipe loads a storage buffer one
/// lane at a time with a branch per lane, and each fetch is a call there, so wider texels
/// mean fewer calls.
enum class Access { Read, Write, ReadWrite, Texels, Texels2, Texels4 };

/// Bytes per texel of a texel binding; 0 for storage buffers.
inline uint32_t texelBytes(Access a) {
  return a == Access::Texels ? 4 : a == Access::Texels2 ? 8 : a == Access::Texels4 ? 16 : 0;
}
/// The view format of a texel binding (R32, R32G32 or R32G32B32A32 uint).
inline VkFormat texelFormat(Access a) {
  return a == Access::Texels4   ? VK_FORMAT_R32G32B32A32_UINT
         : a == Access::Texels2 ? VK_FORMAT_R32G32_UINT
                                : VK_FORMAT_R32_UINT;
}
/// The descriptor type a binding of this access takes.
inline VkDescriptorType descriptorType(Access a) {
  return texelBytes(a) ? VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER : VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
}

/// Everything that makes a kernel. Conventions shared with shaders/common.glsl:
/// specialization constant ids 0, 1, 2 are the workgroup size (local_size_{x,y,z}_id);
/// ids 3, 4, ... are `constants` in order (items per invocation and the like). Binding i
/// of set 0 is buffer i, a storage buffer or, for Access::Texels, a uniform texel buffer.
struct KernelDesc {
  std::string name;                  ///< for messages and timings
  std::span<const uint32_t> spirv;   ///< embedded SPIR-V (jaguar::shaders::...)
  std::vector<Access> bindings;      ///< one per buffer binding, in order
  uint32_t push_constant_bytes = 0;  ///< size of the push-constant block, 0 for none
  std::array<uint32_t, 3> local_size{64, 1, 1};
  std::vector<uint32_t> constants;  ///< specialization constants from id 3 on

  /// Identity for the pipeline cache: SPIR-V, layout and constants.
  uint64_t hash() const;
};

/// A compute pipeline with its layouts. Made through Context::kernel(), which caches it;
/// immutable and shareable across threads once made.
class Kernel {
 public:
  /// Checks the workgroup size and push constants against the device limits
  /// (DeviceLimitError) and compiles the pipeline.
  Kernel(Context& context, const KernelDesc& desc);
  ~Kernel();
  Kernel(const Kernel&) = delete;
  Kernel& operator=(const Kernel&) = delete;

  const KernelDesc& desc() const { return desc_; }
  const std::string& name() const { return desc_.name; }
  VkPipeline pipeline() const { return pipeline_; }
  VkPipelineLayout layout() const { return layout_; }
  VkDescriptorSetLayout setLayout() const { return set_layout_; }
  /// Milliseconds vkCreateComputePipelines took (a warm start makes the slowest first).
  double compileMs() const { return compile_ms_; }

  /// Workgroups to cover `items` along x when each invocation handles `per_invocation`.
  uint32_t groupsFor(uint64_t items, uint32_t per_invocation = 1) const;
  /// The same number of workgroups as a grid that fits maxComputeWorkGroupCount: {n, 1, 1}
  /// when n fits along x, else split over y. Shaders index it with flatWorkgroupIndex()
  /// (shaders/common.glsl) and bounds-check, since the last row may overshoot.
  Groups gridFor(uint64_t items, uint32_t per_invocation = 1) const;

 private:
  VkDevice device_;
  uint32_t max_groups_x_;
  KernelDesc desc_;
  VkDescriptorSetLayout set_layout_ = VK_NULL_HANDLE;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkPipeline pipeline_ = VK_NULL_HANDLE;
  double compile_ms_ = 0;
};

}  // namespace jaguar
