#include "runtime/spirv_layout.hpp"

#include <spirv_cross_c.h>

#include <memory>
#include <stdexcept>
#include <string>

namespace jaguar {
namespace {

// SPIRV-Cross's reflection (its C API) owns the parsing; this reads what a kernel's
// description is checked against out of it.
struct ContextDeleter {
  void operator()(spvc_context_s* c) const { spvc_context_destroy(c); }
};

void check(spvc_result result, spvc_context context, const char* what) {
  if (result != SPVC_SUCCESS)
    throw std::invalid_argument(std::string("not a SPIR-V module (") + what + ": " +
                                spvc_context_get_last_error_string(context) + ")");
}

void add(SpirvLayout& layout, uint32_t binding, SpirvLayout::Binding kind) {
  if (layout.bindings.size() <= binding) layout.bindings.resize(binding + 1, SpirvLayout::Binding::None);
  SpirvLayout::Binding& b = layout.bindings[binding];
  // Several variables may alias one binding (views of a buffer as other types).
  b = (b == SpirvLayout::Binding::None || b == kind) ? kind : SpirvLayout::Binding::Other;
}

}  // namespace

const char* bindingKindName(SpirvLayout::Binding kind) {
  switch (kind) {
    case SpirvLayout::Binding::StorageBuffer:
      return "a storage buffer";
    case SpirvLayout::Binding::TexelBuffer:
      return "a texel buffer";
    case SpirvLayout::Binding::Other:
      return "another kind of resource";
    case SpirvLayout::Binding::None:
      break;
  }
  return "none";
}

SpirvLayout readSpirvLayout(std::span<const uint32_t> words) {
  // SPIRV-Cross takes a module's magic number on trust; a module starts with it.
  if (words.size() < 5 || words[0] != 0x07230203u) throw std::invalid_argument("not a SPIR-V module");
  spvc_context raw = nullptr;
  if (spvc_context_create(&raw) != SPVC_SUCCESS) throw std::runtime_error("SPIRV-Cross: no context");
  const std::unique_ptr<spvc_context_s, ContextDeleter> context(raw);
  spvc_parsed_ir ir = nullptr;
  check(spvc_context_parse_spirv(raw, words.data(), words.size(), &ir), raw, "parse");
  spvc_compiler compiler = nullptr;
  check(spvc_context_create_compiler(raw, SPVC_BACKEND_NONE, ir, SPVC_CAPTURE_MODE_TAKE_OWNERSHIP, &compiler),
        raw, "reflect");
  spvc_resources resources = nullptr;
  check(spvc_compiler_create_shader_resources(compiler, &resources), raw, "resources");

  SpirvLayout layout;
  auto each = [&](spvc_resource_type type, auto&& f) {
    const spvc_reflected_resource* list = nullptr;
    size_t count = 0;
    check(spvc_resources_get_resource_list_for_type(resources, type, &list, &count), raw, "resources");
    for (size_t i = 0; i < count; ++i) f(list[i]);
  };
  auto kindOfImage = [&](const spvc_reflected_resource& r) {
    const spvc_type type = spvc_compiler_get_type_handle(compiler, r.type_id);
    return spvc_type_get_image_dimension(type) == SpvDimBuffer ? SpirvLayout::Binding::TexelBuffer
                                                               : SpirvLayout::Binding::Other;
  };
  // Set 0's bindings: storage buffers, texel buffers (a samplerBuffer or textureBuffer), and any
  // other kind a kernel's description cannot express.
  auto bind = [&](spvc_resource_type type, auto&& kind) {
    each(type, [&](const spvc_reflected_resource& r) {
      if (spvc_compiler_get_decoration(compiler, r.id, SpvDecorationDescriptorSet) != 0) return;
      add(layout, spvc_compiler_get_decoration(compiler, r.id, SpvDecorationBinding), kind(r));
    });
  };
  bind(SPVC_RESOURCE_TYPE_STORAGE_BUFFER, [](const auto&) { return SpirvLayout::Binding::StorageBuffer; });
  bind(SPVC_RESOURCE_TYPE_SAMPLED_IMAGE, kindOfImage);
  bind(SPVC_RESOURCE_TYPE_SEPARATE_IMAGE, kindOfImage);
  for (spvc_resource_type other : {SPVC_RESOURCE_TYPE_UNIFORM_BUFFER, SPVC_RESOURCE_TYPE_STORAGE_IMAGE,
                                   SPVC_RESOURCE_TYPE_SEPARATE_SAMPLERS, SPVC_RESOURCE_TYPE_ATOMIC_COUNTER})
    bind(other, [](const auto&) { return SpirvLayout::Binding::Other; });
  each(SPVC_RESOURCE_TYPE_PUSH_CONSTANT, [&](const spvc_reflected_resource& r) {
    size_t bytes = 0;
    check(spvc_compiler_get_declared_struct_size(
              compiler, spvc_compiler_get_type_handle(compiler, r.base_type_id), &bytes),
          raw, "push constants");
    layout.push_constant_bytes = std::max<uint32_t>(layout.push_constant_bytes, static_cast<uint32_t>(bytes));
  });
  return layout;
}

}  // namespace jaguar
