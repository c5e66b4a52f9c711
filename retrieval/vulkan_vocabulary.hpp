// Vocabulary::quantize on the device: the tree's centres in device buffers and
// shaders/search/vocabulary_descend.comp, one invocation per descriptor. The same greedy descent
// as the CPU's; the distances are summed in another order, so a descriptor almost equally near
// two centres may take the other (tests bound how often).
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "retrieval/vocabulary.hpp"
#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

class VulkanVocabulary {
 public:
  /// Largest branching the kernel takes (its per-invocation arrays).
  static constexpr int kMaxBranching = 16;
  /// Texel-buffer bindings the centres may take (pieces of whole centres).
  static constexpr uint64_t kMaxPieces = 4;
  /// Whether `vocabulary` can go on the device: a branching of at most kMaxBranching, its
  /// centres within kMaxPieces bindings and its slots within maxTexelBufferElements. Where not,
  /// Vocabulary::quantize is the path.
  static bool fits(const DeviceInfo& device, const Vocabulary& vocabulary);
  /// Copies the tree to the device, once per context and vocabulary: instances for the same
  /// pair share the copy (a server's recognizers). The centres go in pieces of at most
  /// `max_binding_bytes` (0: the most a binding of 16-byte texels takes on the device, within
  /// maxStorageBufferRange; tests set it small). Throws
  /// DeviceLimitError where they do not fit.
  VulkanVocabulary(Context& context, const Vocabulary& vocabulary, uint64_t max_binding_bytes = 0);
  /// Pieces the centres take on the device.
  size_t pieces() const;

  /// As Vocabulary::quantize: descriptors.rows x alternatives words (OpenCV-layout SIFT rows,
  /// CV_8U or CV_32F), and into `signatures` (where given) each row's Hamming signature in its
  /// nearest word, as Vocabulary::signatures (summed in another order: a dot product within
  /// rounding of zero may take the other bit). Not thread-safe.
  std::vector<uint32_t> quantize(const cv::Mat& descriptors, int alternatives = 1,
                                 std::vector<uint64_t>* signatures = nullptr);
  /// The vocabulary it copied (its centres' address tells whether a database still uses it).
  const uint8_t* source() const { return source_; }
  /// Device times of the last quantize.
  const std::vector<StageTime>& lastTimes() const { return times_; }

 private:
  Context& context_;
  int branching_ = 0;
  const uint8_t* source_ = nullptr;
  float step_ = 0;  // Vocabulary::step()
  std::shared_ptr<const Kernel> kernel_;
  Sequence sequence_;
  struct Tree;  // the device copy: centres, norms, children
  static std::shared_ptr<const Tree> copyOf(Context& context, const Vocabulary& vocabulary, uint64_t limit);
  std::shared_ptr<const Tree> tree_;
  Buffer descriptors_, words_, signatures_;
  std::vector<StageTime> times_;
};

}  // namespace jaguar
