// The visual vocabulary of descriptor-level voting, the shortlist that survives clutter: a
// hierarchical k-means tree over RootSIFT descriptors (Nister & Stewenius 2006) quantises every
// SIFT descriptor to a word; the inverted file (retrieval/inverted_file.hpp) lists, per word,
// the references that hold it.
//
// Why: a Fisher vector sums all of a frame's descriptors, so when a cover fills a quarter of
// a cluttered frame the clutter dominates it and the true reference falls out of the
// shortlist. Voting counts the words the frame shares with each reference: clutter adds votes
// spread thin over many references, while the cover's own features vote for it.
//
// The tree has a byte format for the index file (index_builder/index_file.hpp).
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "pipeline/features.hpp"

namespace jaguar {

struct VocabularyOptions {
  /// Children per tree node.
  int branching = 10;
  /// Tree levels: at most branching^depth words. 6: ~490k words at 10k references (7M
  /// features; ~65 MB of centres); 7 words barely better for twice the memory
  /// (docs/accuracy.md, "Ablations").
  int depth = 6;
  /// k-means iterations per node.
  int iterations = 8;
  /// Descriptors sampled (evenly over the references) to train the tree.
  int64_t max_samples = 2'000'000;
  uint64_t seed = 1;
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// Bits of a descriptor's Hamming signature (Vocabulary::signatures).
inline constexpr int kSignatureBits = 64;

/// Called as training or quantisation progresses: (done, total).
using VocabularyProgress = std::function<void(size_t, size_t)>;

/// The vocabulary tree. Descriptors are OpenCV-layout SIFT (CV_8U or CV_32F, N x 128); they are
/// compared as RootSIFT (the square root of the L1-normalised descriptor, Arandjelovic &
/// Zisserman 2012), whose L2 distance is the Hellinger kernel's.
class Vocabulary {
 public:
  Vocabulary() = default;
  Vocabulary(Vocabulary&&) = default;  // the owned centres' buffer moves along
  Vocabulary& operator=(Vocabulary&&) = default;
  Vocabulary(const Vocabulary&) = delete;  // a copy would point into the original
  /// Hierarchical k-means (k-means++ seeding) on `descriptors`. A node becomes a leaf (a word)
  /// at `depth` or when it holds fewer than 2 x branching samples. Deterministic for a seed.
  /// Throws std::invalid_argument for bad options or fewer than `branching` descriptors.
  static Vocabulary train(const cv::Mat& descriptors, const VocabularyOptions& options,
                          const VocabularyProgress& progress = {});

  /// The word of each descriptor row (greedy descent), into `words` (descriptors.rows x
  /// alternatives entries: row i's nearest word at i * alternatives, then the next nearest
  /// leaves under the same node, nearest first, the nearest repeated where there are fewer).
  /// Uses every core for many rows. Throws std::invalid_argument unless 1 <= alternatives <=
  /// branching. With `signatures` (descriptors.rows entries), each row's signature in its
  /// nearest word too, as signatures() gives it, from the same descent.
  void quantize(const cv::Mat& descriptors, uint32_t* words, int alternatives = 1,
                uint64_t* signatures = nullptr) const;
  std::vector<uint32_t> quantize(const cv::Mat& descriptors, int alternatives = 1,
                                 std::vector<uint64_t>* signatures = nullptr) const;

  /// Hamming embedding (Jegou, Douze & Schmid 2008): where in its word a descriptor lies, in
  /// kSignatureBits bits: signatureOf its RootSIFT minus its word's centre. Descriptors of one
  /// word whose signatures differ in few bits lie near each other, so the checked votes compare
  /// these 8 bytes instead of the 128-byte descriptors. `words`: one per descriptor row (as
  /// quantize gives them); throws std::invalid_argument otherwise or for a word out of range.
  std::vector<uint64_t> signatures(const cv::Mat& descriptors, std::span<const uint32_t> words) const;
  /// The signature of a residual (128 floats): bit b is the sign of its dot product with row b
  /// of a fixed orthonormal projection, the Walsh-Hadamard row b of 64 (Sylvester order) over
  /// both halves of the residual times signatureSigns(); computed as the transform itself.
  static uint64_t signatureOf(const float* residual);
  /// 128 fixed random signs (+1 or -1), the same on every machine (splitmix64), so that the
  /// signatures a build stored and a frame's agree.
  static std::span<const float> signatureSigns();
  /// The version of this definition, which the index records beside the signatures: another
  /// version's are made again (jaguar-index compact).
  static constexpr uint32_t kSignatureVersion = 1;

  uint32_t words() const { return words_; }
  int branching() const { return branching_; }
  int depth() const { return depth_; }

  /// The tree as quantize() reads it, for a device copy (retrieval/vulkan_vocabulary.hpp):
  /// node n's child slot c is s = n * branching + c, its centre centres()[s * 128 ..] in bytes
  /// (component = byte x step()), the squared norm of that centre norms()[s], and
  /// children()[s] >= 0 an inner node, -(w + 1) word w, or kNoChild (an unused slot).
  ///
  /// Why bytes: a centre's components (RootSIFT, at most 1) keep 8 bits of a step of
  /// max / 255, a quarter of the floats' memory; the descent is a gather of 6 x branching
  /// centres per descriptor, so its cost on a device follows those bytes.
  static constexpr int32_t kNoChild = std::numeric_limits<int32_t>::min();
  std::span<const uint8_t> centres() const { return centres_; }
  float step() const { return step_; }
  std::span<const float> norms() const { return norms_; }
  std::span<const int32_t> children() const { return child_; }

  std::vector<uint8_t> serialize() const;
  /// Throws std::runtime_error naming what is wrong for bytes serialize() did not write.
  /// `borrow`: the centres (most of the bytes: ~70 MB for 500k words) stay in `bytes`, which
  /// must then outlive the vocabulary (a memory-mapped index is shared by every process).
  static Vocabulary deserialize(std::span<const uint8_t> bytes, bool borrow = false);

 private:
  int branching_ = 0, depth_ = 0;
  uint32_t words_ = 0;
  // Node n's children c = 0..branching-1: centre at centres_[(n * branching + c) * 128] (bytes
  // of step_), squared norm at norms_[n * branching + c], and child_[n * branching + c]: >= 0
  // an inner node, -(w + 1) word w, kNoChild for an unused slot.
  std::span<const uint8_t> centres_;  // owned_ or borrowed
  std::vector<uint8_t> owned_;
  float step_ = 0;
  std::vector<float> norms_;
  std::vector<int32_t> child_;
  std::vector<uint32_t> word_slot_;  // word w's slot (its centre), from child_
  void indexWords();
};

}  // namespace jaguar
