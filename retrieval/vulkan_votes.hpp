// InvertedFile::checkedVotes on the device: the inverted file's postings and every reference
// descriptor in device buffers, and shaders/search/checked_votes.comp, one invocation per frame
// feature checking the postings of its word. The distances are integers, so the votes are the
// CPU's exactly; the host reads back only the votes (a few thousand) and ranks them.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "retrieval/inverted_file.hpp"
#include "retrieval/references.hpp"
#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

class VulkanCheckedVotes {
 public:
  /// Whether the database's postings fit one storage-buffer binding (the descriptors are cut
  /// into as many as they need, by reference). Where not, InvertedFile::checkedVotes is the path.
  static bool fits(const DeviceInfo& device, const ReferenceDatabase& database);
  /// Copies the postings and the descriptors to the device, once per context and database:
  /// instances for the same pair share the copy. The descriptors go in pieces of whole
  /// references of at most `max_binding_bytes` (0: the device's maxStorageBufferRange; tests
  /// set it small), one dispatch each. Throws DeviceLimitError where !fits,
  /// std::invalid_argument for a database without an inverted file.
  VulkanCheckedVotes(Context& context, const ReferenceDatabase& database, uint64_t max_binding_bytes = 0);
  /// Pieces the descriptors take on the device.
  size_t pieces() const;

  /// As InvertedFile::checkedVotes with one word per frame feature (`descriptors`: N x 128,
  /// as descriptorsAsBytes takes them; `words`: N). Not thread-safe.
  std::vector<CheckedVote> collect(const cv::Mat& descriptors, std::span<const uint32_t> words,
                                   const CheckedVoteOptions& options);
  /// The database it copied.
  const ReferenceDatabase* source() const { return source_; }
  const std::vector<StageTime>& lastTimes() const { return times_; }

 private:
  Context& context_;
  const ReferenceDatabase* source_;
  const InvertedFile* inverted_;
  struct Copy;  // the device copy: postings, where each row's features start, descriptors
  static std::shared_ptr<const Copy> copyOf(Context& context, const ReferenceDatabase& database,
                                            uint64_t limit);
  std::shared_ptr<const Copy> copy_;
  std::shared_ptr<const Kernel> kernel_;
  Sequence sequence_;
  Buffer frame_, ranges_, votes_;  // reused across calls; grown on demand
  std::vector<StageTime> times_;
};

}  // namespace jaguar
