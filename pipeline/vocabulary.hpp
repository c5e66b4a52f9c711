// Descriptor-level voting, the shortlist that survives clutter (issue 9): a visual vocabulary
// (a hierarchical k-means tree over RootSIFT descriptors, Nister & Stewenius 2006) quantises
// every SIFT descriptor to a word; an inverted file lists, per word, the references that hold
// it, and ranks references by the tf-idf cosine of their word histograms with the frame's.
//
// Why: a Fisher vector sums all of a frame's descriptors, so when a cover fills a quarter of
// a cluttered frame the clutter dominates it and the true reference falls out of the
// shortlist (issue 7: shortlist recall = top-1 accuracy, 55-65%). Voting counts the words the
// frame shares with each reference: clutter adds votes spread thin over many references, while
// the cover's own features vote for it.
//
// Both structures have a byte format for the index file (index_builder/index_file.hpp). The
// inverted file is borrowed from those bytes (a memory-mapped file is shared, not copied).
#pragma once

#include <cstdint>
#include <functional>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "pipeline/features.hpp"

namespace jaguar {

struct VocabularyOptions {
  /// Children per tree node.
  int branching = 10;
  /// Tree levels: at most branching^depth words. 6 by default: ~490k words at 10k references
  /// (7M features; ~250 MB of centres). On 150 synthetic cluttered queries against 10k covers
  /// (jaguar-eval, 400x533) top-1 at K = 1 / 10 was 73.7 / 80.5% with depth 5 (98k words;
  /// trained on 1M samples), 82.0 / 88.7% with 6 (2M), 82.7 / 91.7% with 7 (4M; 934k words,
  /// twice the memory); the paper's
  /// Fisher-vector shortlist gave 61.7 / 69.2%.
  int depth = 6;
  /// k-means iterations per node.
  int iterations = 8;
  /// Descriptors sampled (evenly over the references) to train the tree.
  int64_t max_samples = 2'000'000;
  uint64_t seed = 1;
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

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
  /// branching.
  void quantize(const cv::Mat& descriptors, uint32_t* words, int alternatives = 1) const;
  std::vector<uint32_t> quantize(const cv::Mat& descriptors, int alternatives = 1) const;

  uint32_t words() const { return words_; }
  int branching() const { return branching_; }
  int depth() const { return depth_; }

  std::vector<uint8_t> serialize() const;
  /// Throws std::runtime_error naming what is wrong for bytes serialize() did not write.
  /// `borrow`: the centres (most of the bytes: ~280 MB for 500k words) stay in `bytes`, which
  /// must then outlive the vocabulary (a memory-mapped index is shared by every process).
  static Vocabulary deserialize(std::span<const uint8_t> bytes, bool borrow = false);

 private:
  int branching_ = 0, depth_ = 0;
  uint32_t words_ = 0;
  // Node n's children c = 0..branching-1: centre at centres_[(n * branching + c) * 128], squared
  // norm at norms_[n * branching + c], and child_[n * branching + c]: >= 0 an inner node,
  // -(w + 1) word w, kNoChild for an unused slot.
  std::span<const float> centres_;  // owned_ or borrowed
  std::vector<float> owned_, norms_;
  std::vector<int32_t> child_;
};

/// One search answer: a reference row and its score (tf-idf cosine, 0..1).
struct VoteHit {
  uint32_t row = 0;
  float score = 0;
};

/// Settings of InvertedFile::searchChecked.
struct CheckedVoteOptions {
  /// A reference feature votes for its reference only when its descriptor lies within this L2
  /// distance of the frame's (OpenCV's SIFT scale: unit descriptors times 512).
  float max_distance = 250;
  /// Words with more postings are skipped (stop words: little evidence, much work).
  int max_postings = 20000;
  /// Scale scores by 1 / sqrt(|tf-idf histogram|): references with many features get more
  /// chance votes. On 150 synthetic cluttered queries against 10k covers (400x533, K = 1):
  /// 89.5% with, 88.0% without; plain tf-idf (no check) 82.0%. max_distance 200 and 300 gave
  /// 86.5 and 87.2% (250: 88.0%), looking up 3 words per feature 88.7%: within the noise of
  /// one or two queries, so 1 word, at the lower cost.
  bool normalise = true;
  /// Weak geometric consistency (Jegou, Douze & Schmid 2008), where the keypoints are given:
  /// the `rerank` best references are scored again by the votes of their largest bin of
  /// (rotation, scale change) between the frame's and the reference's keypoints, with its
  /// neighbours. A cover's matches agree on both; clutter's chance votes spread over all bins.
  bool geometry = true;
  int rerank = 200;
  /// Bins: rotation in 360 / angle_bins degree steps; log2 of the scale change in scale_step
  /// steps over [-scale_range, scale_range] (beyond it: the outer bins).
  int angle_bins = 16;
  float scale_step = 0.5f;
  float scale_range = 4.0f;
  /// Spatial re-ranking: the `spatial` best after the geometric re-ranking are ranked again by
  /// the inliers of a RANSAC homography (6 px, `spatial_iterations`) fitted to their votes' keypoint
  /// pairs (at least 8), the reference's keypoint to the frame's (0: off). Needs `geometry` and
  /// the keypoints. Top-1 at K = 1 / 5 (jaguar-eval, 400x533, off -> 30): synthetic queries
  /// against 10k covers 95.2 / 97.8 -> 97.4 / 98.2% (the published 600) and 94.1 / 95.3 ->
  /// 95.7 / 96.9% (the generator's next 600); queries/smvs against 11,649 references 89.5 /
  /// 93.0 -> 95.0 / 95.0%; queries/books, paintings and dvd the same at K = 5, one query either
  /// way at K = 1. 60 gave the same as 30.
  int spatial = 30;
  /// RANSAC iterations of the spatial re-ranking per candidate (at most: OpenCV stops early once
  /// its confidence is reached, which wrong candidates with few inliers never do).
  int spatial_iterations = 200;
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// A reference's descriptors (row r: features x 128 bytes, in keypoint order).
using DescriptorRows = std::function<const uint8_t*(uint32_t row)>;
/// A reference's keypoints (row r: as many as its descriptors), for CheckedVoteOptions::geometry.
using KeypointRows = std::function<const Keypoint*(uint32_t row)>;

/// The inverted file over the references' words: one posting (reference, feature) per feature.
class InvertedFile {
 public:
  /// The byte format from every reference's words (row r = reference r; an empty list: a
  /// reference never returned). Words are < `vocabulary_words`; throws std::invalid_argument
  /// for one that is not.
  static std::vector<uint8_t> build(uint32_t vocabulary_words,
                                    const std::vector<std::span<const uint32_t>>& rows);

  /// A view of bytes from build() (which must outlive it, 8-byte aligned). Throws
  /// std::runtime_error for bytes build() did not write.
  static InvertedFile borrow(std::span<const uint8_t> bytes);

  /// The k best-scoring references for a frame's words (best first, ties to the lower row);
  /// fewer when fewer references share a word with the frame. Thread-safe.
  std::vector<VoteHit> search(std::span<const uint32_t> words, int k) const;

  /// Voting with a descriptor check (in the spirit of Hamming embedding, with the real
  /// descriptors): each frame feature (`descriptors` row i, with `words` i*m .. i*m+m-1: one
  /// or several words per feature, Vocabulary::quantize with alternatives) votes once per
  /// reference, idf x (1 - d^2 / max^2) for the nearest feature of that reference in its words
  /// within max_distance. Clutter rarely lies that near a reference feature, so its votes fade.
  /// With the frame's `keypoints` (one per descriptor row) and `reference_keypoints`, and
  /// options.geometry, the best references are re-ranked by geometric consistency. The frame's
  /// features are taken on all cores: `reference` and `reference_keypoints` must be thread-safe.
  std::vector<VoteHit> searchChecked(const cv::Mat& descriptors, std::span<const uint32_t> words, int k,
                                     const DescriptorRows& reference, const CheckedVoteOptions& options = {},
                                     std::span<const Keypoint> keypoints = {},
                                     const KeypointRows& reference_keypoints = {}) const;

  uint64_t rows() const { return rows_; }
  uint32_t words() const { return words_; }

 private:
  struct Posting {
    uint32_t row, feature;
  };
  void checkWord(uint32_t word) const;
  uint32_t words_ = 0;
  uint64_t rows_ = 0;
  const float* idf_ = nullptr;           // per word: log(references / references holding it)
  const float* inverse_norm_ = nullptr;  // per row: 1 / |tf-idf histogram| (0: no words)
  const uint64_t* offsets_ = nullptr;    // words + 1: postings of word w at [offsets[w], offsets[w+1])
  const Posting* postings_ = nullptr;
};

}  // namespace jaguar
