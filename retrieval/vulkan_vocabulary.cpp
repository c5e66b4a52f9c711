#include "retrieval/vulkan_vocabulary.hpp"

#include <jaguar/shaders.hpp>
#include <stdexcept>
#include <tuple>

#include "pipeline/matcher.hpp"
#include "runtime/error.hpp"
#include "runtime/shared_copies.hpp"

namespace jaguar {

namespace {

constexpr uint32_t kWorkgroup = 64;
constexpr uint64_t kRowBytes = 128 * sizeof(float);  // a descriptor row
constexpr uint64_t kCentreBytes = 128;               // a centre: a byte per component

// The push constants of search/vocabulary_descend.comp.
struct DescendPush {
  uint32_t rows;
  uint32_t branching;
  uint32_t alternatives;
  uint32_t piece_slots;  // child slots per piece of the centres
  float step;            // Vocabulary::step(): a centre's component is its byte times this
  uint32_t with_signatures;
};

// Child slots per piece of the centres: as many as one binding holds, whole.
uint64_t pieceSlots(uint64_t limit) { return limit / kCentreBytes; }

// Bytes one texel binding of 16-byte texels may take on `device`.
uint64_t texelBindingBytes(const DeviceInfo& device) {
  return std::min(device.max_storage_buffer_range, device.max_texel_buffer_elements * 16);
}

}  // namespace

bool VulkanVocabulary::fits(const DeviceInfo& device, const Vocabulary& vocabulary) {
  const uint64_t slots = vocabulary.centres().size() / kCentreBytes;
  return vocabulary.words() > 0 && vocabulary.branching() <= kMaxBranching && slots < (uint64_t(1) << 32) &&
         slots <= device.max_texel_buffer_elements &&  // the norms and children, a texel per slot
         slots <= kMaxPieces * pieceSlots(texelBindingBytes(device));
}

VulkanVocabulary::VulkanVocabulary(Context& context, const Vocabulary& vocabulary, uint64_t max_binding_bytes)
    : context_(context),
      branching_(vocabulary.branching()),
      source_(vocabulary.centres().data()),
      step_(vocabulary.step()),
      sequence_(context) {
  if (!fits(context.device(), vocabulary))
    throw DeviceLimitError(
        "VulkanVocabulary: a vocabulary of " + std::to_string(vocabulary.centres().size_bytes()) +
        " bytes of centres and branching " + std::to_string(branching_) + " does not fit " +
        std::to_string(kMaxPieces) + " texel-buffer bindings on " + context.device().name);
  const uint64_t device_limit = texelBindingBytes(context.device());
  const uint64_t limit = max_binding_bytes ? std::min(max_binding_bytes, device_limit) : device_limit;
  if (vocabulary.centres().size() / kCentreBytes > kMaxPieces * pieceSlots(limit))
    throw DeviceLimitError("VulkanVocabulary: the centres do not fit " + std::to_string(kMaxPieces) +
                           " bindings of " + std::to_string(limit) + " bytes");
  // The descriptors and the centres' pieces as 16-byte texels, the norms and children as 4-byte
  // ones, the signs and the outputs storage buffers (shaders/search/vocabulary_descend.comp).
  const Access T4 = Access::Texels4, T = Access::Texels;
  const std::vector<Access> bindings{
      T4, T4, T, T, Access::ReadWrite, T4, T4, T4, Access::Read, Access::ReadWrite};
  kernel_ = context.kernel({"vocabulary_descend",
                            shaders::search_vocabulary_descend,
                            bindings,
                            sizeof(DescendPush),
                            {kWorkgroup, 1, 1},
                            {}});
  tree_ = copyOf(context, vocabulary, limit);
}

struct VulkanVocabulary::Tree {
  std::vector<Buffer> centres;  // pieces of piece_slots child slots
  uint64_t piece_slots = 0;
  Buffer norms, children;
  Buffer signs;  // Vocabulary::signatureSigns()
};

size_t VulkanVocabulary::pieces() const { return tree_->centres.size(); }

std::shared_ptr<const VulkanVocabulary::Tree> VulkanVocabulary::copyOf(Context& context,
                                                                       const Vocabulary& vocabulary,
                                                                       uint64_t limit) {
  static SharedCopies<std::tuple<const Context*, const uint8_t*, uint64_t>, Tree> copies;
  return copies.get(std::make_tuple(&context, vocabulary.centres().data(), limit), [&] {
    auto tree = std::make_shared<Tree>();
    const std::span<const uint8_t> centres = vocabulary.centres();
    const uint64_t slots = centres.size() / kCentreBytes;
    tree->piece_slots = std::min<uint64_t>(pieceSlots(limit), std::max<uint64_t>(slots, 1));
    for (uint64_t first = 0; first < slots; first += tree->piece_slots) {
      const uint64_t n = std::min(tree->piece_slots, slots - first);
      tree->centres.emplace_back(context, n * kCentreBytes, MemoryUsage::Device, "vocabulary centres");
      upload(context, tree->centres.back(), centres.data() + first * kCentreBytes, n * kCentreBytes);
    }
    tree->norms = Buffer(context, vocabulary.norms().size_bytes(), MemoryUsage::Device, "vocabulary norms");
    tree->children =
        Buffer(context, vocabulary.children().size_bytes(), MemoryUsage::Device, "vocabulary children");
    upload<float>(context, tree->norms, vocabulary.norms());
    upload<int32_t>(context, tree->children, vocabulary.children());
    const std::span<const float> signs = Vocabulary::signatureSigns();
    tree->signs = Buffer(context, signs.size_bytes(), MemoryUsage::Device, "signature signs");
    upload<float>(context, tree->signs, signs);
    return tree;
  });
}

std::vector<uint32_t> VulkanVocabulary::quantize(const cv::Mat& descriptors, int alternatives,
                                                 std::vector<uint64_t>* signatures) {
  const cv::Mat floats = descriptorsAsFloat(descriptors, "VulkanVocabulary::quantize");
  if (alternatives < 1 || alternatives > branching_)
    throw std::invalid_argument("VulkanVocabulary::quantize: alternatives must lie in [1, branching]");
  times_.clear();
  const uint32_t rows = uint32_t(floats.rows);
  if (signatures) signatures->clear();
  if (rows == 0) return {};
  if (uint64_t(rows) * kRowBytes > texelBindingBytes(context_.device()))
    throw DeviceLimitError("VulkanVocabulary::quantize: " + std::to_string(rows) +
                           " descriptors exceed one texel-buffer binding on " + context_.device().name);
  const uint64_t in_bytes = uint64_t(rows) * kRowBytes,
                 out_bytes = uint64_t(rows) * uint64_t(alternatives) * 4;
  ensureCapacity(context_, descriptors_, in_bytes, "vocabulary queries");
  ensureCapacity(context_, words_, out_bytes, "vocabulary words");
  const uint64_t signature_bytes = signatures ? uint64_t(rows) * sizeof(uint64_t) : 16;
  ensureCapacity(context_, signatures_, signature_bytes, "vocabulary signatures");
  upload(context_, descriptors_, floats.ptr<float>(), in_bytes);
  sequence_.begin();
  sequence_.timestamp("start");
  // Bindings 1, 5, 6, 7: the pieces of the centres (the first again where there are fewer).
  const auto piece = [&](size_t i) -> const Buffer& {
    return tree_->centres[i < tree_->centres.size() ? i : 0];
  };
  sequence_.dispatch(*kernel_,
                     {BufferRange(descriptors_, 0, in_bytes), piece(0), tree_->norms, tree_->children,
                      BufferRange(words_, 0, out_bytes), piece(1), piece(2), piece(3), tree_->signs,
                      BufferRange(signatures_, 0, signature_bytes)},
                     kernel_->gridFor(rows),
                     DescendPush{rows, uint32_t(branching_), uint32_t(alternatives),
                                 uint32_t(tree_->piece_slots), step_, signatures ? 1u : 0u});
  sequence_.timestamp("words");
  sequence_.eval();
  times_ = sequence_.stageTimes();
  if (signatures) *signatures = download<uint64_t>(context_, signatures_, rows);
  return download<uint32_t>(context_, words_, size_t(rows) * size_t(alternatives));
}

}  // namespace jaguar
