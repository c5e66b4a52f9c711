// InvertedFile::checkedVotes on the device: the inverted file's postings, each with its
// reference feature's signature (or, for an index without them, the descriptors beside), in
// device buffers, and shaders/search/checked_votes.comp, one invocation per frame feature
// checking the postings of its word. The distances are integers, so the votes are the CPU's exactly; the host reads back
// only the votes (a few thousand) and ranks them.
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
  /// Whether the device can hold the database's postings and its references' signatures (or
  /// descriptors, where `signatures` is false or it has none) within half its memory, each
  /// reference's within one storage-buffer binding. Where not, InvertedFile::checkedVotes is
  /// the path.
  static bool fits(const DeviceInfo& device, const ReferenceDatabase& database, bool signatures = true);
  /// Copies the postings and the signatures (`signatures` and the database has them) or the
  /// descriptors to the device, once per context and database: instances for the same pair
  /// share the copy. Both go in pieces of at most `max_binding_bytes` (0: the device's
  /// maxStorageBufferRange; tests set it small): the postings of whole words, the features of
  /// whole references; one dispatch per pair. Throws DeviceLimitError where !fits,
  /// std::invalid_argument for a database without an inverted file.
  VulkanCheckedVotes(Context& context, const ReferenceDatabase& database, uint64_t max_binding_bytes = 0,
                     bool signatures = true);
  /// Whether the votes are checked by signatures (collect then needs the frame's).
  bool bySignatures() const;
  /// Pieces the postings take on the device.
  size_t postingPieces() const;
  /// Pieces the references' descriptors take on the device (1 by signatures: they ride in the
  /// postings).
  size_t pieces() const;

  /// As InvertedFile::checkedVotes with one word per frame feature (`descriptors`: N x 128,
  /// as descriptorsAsBytes takes them; `words`: N; `signatures`: N where bySignatures(), as
  /// Vocabulary::signatures gives them). Not thread-safe.
  std::vector<CheckedVote> collect(const cv::Mat& descriptors, std::span<const uint32_t> words,
                                   const CheckedVoteOptions& options,
                                   std::span<const uint64_t> signatures = {});
  /// The database it copied.
  const ReferenceDatabase* source() const { return source_; }
  const std::vector<StageTime>& lastTimes() const { return times_; }

 private:
  Context& context_;
  const ReferenceDatabase* source_;
  const InvertedFile* inverted_;
  struct Copy;  // the device copy: postings, where each row's features start, signatures or descriptors
  static std::shared_ptr<const Copy> copyOf(Context& context, const ReferenceDatabase& database,
                                            uint64_t limit, bool signatures);
  std::shared_ptr<const Copy> copy_;
  std::shared_ptr<const Kernel> kernel_;
  Sequence sequence_;
  Buffer frame_, ranges_, votes_;  // reused across calls; grown on demand
  std::vector<StageTime> times_;
};

}  // namespace jaguar
