// What a compute shader's SPIR-V declares of its interface: the kind of each binding of
// descriptor set 0 and the bytes of its push-constant block. A kernel's description (its
// bindings' Access, its push-constant size) is checked against it, so that a description that
// drifts from its shader fails where the kernel is made, with a message, not as garbage.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace jaguar {

struct SpirvLayout {
  enum class Binding { None, StorageBuffer, TexelBuffer, Other };
  /// Set 0's bindings by number (None: not declared).
  std::vector<Binding> bindings;
  /// Bytes the push-constant block spans (0: none).
  uint32_t push_constant_bytes = 0;
};

/// Reads the layout from SPIR-V words; throws std::invalid_argument for words that are not a
/// SPIR-V module.
SpirvLayout readSpirvLayout(std::span<const uint32_t> spirv);

/// "a storage buffer", "a texel buffer", "another kind of resource", "none".
const char* bindingKindName(SpirvLayout::Binding kind);

}  // namespace jaguar
