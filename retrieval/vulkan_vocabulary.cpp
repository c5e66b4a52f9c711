#include "retrieval/vulkan_vocabulary.hpp"

#include <jaguar/shaders.hpp>
#include <map>
#include <mutex>
#include <stdexcept>

#include "runtime/error.hpp"

namespace jaguar {

namespace {

constexpr uint32_t kWorkgroup = 64;
constexpr uint64_t kRowBytes = 128 * sizeof(float);

// The push constants of search/vocabulary_descend.comp.
struct DescendPush {
  uint32_t rows;
  uint32_t branching;
  uint32_t alternatives;
};

}  // namespace

bool VulkanVocabulary::fits(const DeviceInfo& device, const Vocabulary& vocabulary) {
  return vocabulary.words() > 0 && vocabulary.branching() <= kMaxBranching &&
         vocabulary.centres().size_bytes() <= device.max_storage_buffer_range;
}

VulkanVocabulary::VulkanVocabulary(Context& context, const Vocabulary& vocabulary)
    : context_(context),
      branching_(vocabulary.branching()),
      source_(vocabulary.centres().data()),
      sequence_(context) {
  if (!fits(context.device(), vocabulary))
    throw DeviceLimitError("VulkanVocabulary: a vocabulary of " +
                           std::to_string(vocabulary.centres().size_bytes()) +
                           " bytes of centres and branching " + std::to_string(branching_) +
                           " does not fit one storage-buffer binding on " + context.device().name);
  kernel_ = context.kernel({"vocabulary_descend",
                            shaders::search_vocabulary_descend,
                            {Access::Read, Access::Read, Access::Read, Access::Read, Access::ReadWrite},
                            sizeof(DescendPush),
                            {kWorkgroup, 1, 1},
                            {}});
  tree_ = copyOf(context, vocabulary);
}

struct VulkanVocabulary::Tree {
  Buffer centres, norms, children;
};

std::shared_ptr<const VulkanVocabulary::Tree> VulkanVocabulary::copyOf(Context& context,
                                                                       const Vocabulary& vocabulary) {
  static std::mutex mutex;
  static std::map<std::pair<const Context*, const float*>, std::weak_ptr<const Tree>> copies;
  std::lock_guard lock(mutex);
  const auto key = std::make_pair(&context, vocabulary.centres().data());
  if (auto shared = copies[key].lock()) return shared;
  auto tree = std::make_shared<Tree>();
  tree->centres =
      Buffer(context, vocabulary.centres().size_bytes(), MemoryUsage::Device, "vocabulary centres");
  tree->norms = Buffer(context, vocabulary.norms().size_bytes(), MemoryUsage::Device, "vocabulary norms");
  tree->children =
      Buffer(context, vocabulary.children().size_bytes(), MemoryUsage::Device, "vocabulary children");
  upload<float>(context, tree->centres, vocabulary.centres());
  upload<float>(context, tree->norms, vocabulary.norms());
  upload<int32_t>(context, tree->children, vocabulary.children());
  for (auto it = copies.begin(); it != copies.end();)
    it = it->second.expired() ? copies.erase(it) : std::next(it);
  copies[key] = tree;
  return tree;
}

std::vector<uint32_t> VulkanVocabulary::quantize(const cv::Mat& descriptors, int alternatives) {
  if (descriptors.rows > 0 &&
      (descriptors.cols != 128 || (descriptors.type() != CV_8U && descriptors.type() != CV_32F)))
    throw std::invalid_argument("VulkanVocabulary::quantize: descriptors must be N x 128, CV_8U or CV_32F");
  if (alternatives < 1 || alternatives > branching_)
    throw std::invalid_argument("VulkanVocabulary::quantize: alternatives must lie in [1, branching]");
  times_.clear();
  const uint32_t rows = uint32_t(std::max(descriptors.rows, 0));
  if (rows == 0) return {};
  if (uint64_t(rows) * kRowBytes > context_.device().max_storage_buffer_range)
    throw DeviceLimitError("VulkanVocabulary::quantize: " + std::to_string(rows) +
                           " descriptors exceed one storage-buffer binding on " + context_.device().name);
  cv::Mat floats;
  descriptors.convertTo(floats, CV_32F);
  if (!floats.isContinuous()) floats = floats.clone();
  const uint64_t in_bytes = uint64_t(rows) * kRowBytes,
                 out_bytes = uint64_t(rows) * uint64_t(alternatives) * 4;
  ensureCapacity(context_, descriptors_, in_bytes, "vocabulary queries");
  ensureCapacity(context_, words_, out_bytes, "vocabulary words");
  upload(context_, descriptors_, floats.ptr<float>(), in_bytes);
  sequence_.begin();
  sequence_.timestamp("start");
  sequence_.dispatch(*kernel_,
                     {BufferRange(descriptors_, 0, in_bytes), tree_->centres, tree_->norms, tree_->children,
                      BufferRange(words_, 0, out_bytes)},
                     kernel_->gridFor(rows), DescendPush{rows, uint32_t(branching_), uint32_t(alternatives)});
  sequence_.timestamp("words");
  sequence_.eval();
  times_ = sequence_.stageTimes();
  return download<uint32_t>(context_, words_, size_t(rows) * size_t(alternatives));
}

}  // namespace jaguar
