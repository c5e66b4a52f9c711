// The inverted file of descriptor-level voting: per word of the vocabulary
// (retrieval/vocabulary.hpp), the references' features that hold it; a frame's words rank the
// references by the tf-idf cosine of their word histograms, or by votes checked against the
// features' descriptors and keypoints (searchChecked).
//
// It has a byte format for the index file (index_builder/index_file.hpp), and is borrowed from
// those bytes (a memory-mapped file is shared, not copied).
#pragma once

#include <cstdint>
#include <functional>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "pipeline/features.hpp"
#include "pipeline/homography_ransac.hpp"

namespace jaguar {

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
  /// chance votes. (How these defaults were chosen: docs/accuracy.md, "Ablations".)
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
  /// the most inliers (6 px) of `spatial_iterations` RANSAC hypotheses fitted to their votes'
  /// keypoint pairs (at least 8), the reference's keypoint to the frame's
  /// (pipeline/homography_ransac.hpp; 0: off). Needs `geometry` and the keypoints: small covers
  /// in clutter gather few votes, but the votes that are theirs agree on one homography.
  int spatial = 30;
  /// Hypotheses of the spatial re-ranking per candidate (all are scored).
  int spatial_iterations = 200;
  /// Where the references' Hamming signatures are given (Vocabulary::signatures) and the frame
  /// feature has one word, its votes are checked by signatures instead of descriptors: a
  /// reference feature votes when at most `max_hamming` of the 64 bits differ.
  bool signatures = true;
  int max_hamming = 22;
  /// The integer the squared distances are compared with (a vote's is below it):
  /// max_distance squared, or (max_hamming + 1) squared for signatures, whose distance is the
  /// number of differing bits.
  int maxSquaredDistance(bool hamming = false) const {
    return hamming ? (max_hamming + 1) * (max_hamming + 1) : int(max_distance * max_distance);
  }
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// One checked vote: frame feature `query` for reference `row`, through that reference's
/// nearest feature (`feature`) among the postings of the query's words, worth `value`.
struct CheckedVote {
  uint32_t row = 0, feature = 0, query = 0;
  float value = 0;
  bool operator==(const CheckedVote&) const = default;
};

/// A reference's descriptors (row r: features x 128 bytes, in keypoint order).
using DescriptorRows = std::function<const uint8_t*(uint32_t row)>;
/// A reference's Hamming signatures (row r: one per descriptor; Vocabulary::signatures).
using SignatureRows = std::function<const uint64_t*(uint32_t row)>;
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

  /// build()'s bytes for `rows` where `base` holds them for its first base.rows() rows
  /// (unchanged, the others added after them): the base's postings copied word by word rather
  /// than gathered again, idf and norms recomputed. The same bytes as build(), in a fraction of
  /// its time (an online add).
  static std::vector<uint8_t> extend(const InvertedFile& base,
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
  /// `spatial` scores the spatial re-ranking's hypotheses (null: a CpuHomographyRansac).
  std::vector<VoteHit> searchChecked(const cv::Mat& descriptors, std::span<const uint32_t> words, int k,
                                     const DescriptorRows& reference, const CheckedVoteOptions& options = {},
                                     std::span<const Keypoint> keypoints = {},
                                     const KeypointRows& reference_keypoints = {},
                                     HomographyRansac* spatial = nullptr) const;

  /// searchChecked's first half: every checked vote of the frame, by query, then row. With the
  /// frame's `signatures` (one per descriptor row, of its first word) and the references'
  /// (options.signatures, one word per feature), votes are checked by signatures.
  std::vector<CheckedVote> checkedVotes(const cv::Mat& descriptors, std::span<const uint32_t> words,
                                        const DescriptorRows& reference, const CheckedVoteOptions& options,
                                        std::span<const uint64_t> signatures = {},
                                        const SignatureRows& reference_signatures = {}) const;
  /// searchChecked's second half: the references' scores from `votes` (by query, then row; as
  /// checkedVotes gives them), then the re-rankings.
  std::vector<VoteHit> rankVotes(const std::vector<CheckedVote>& votes, int k,
                                 const CheckedVoteOptions& options, std::span<const Keypoint> keypoints = {},
                                 const KeypointRows& reference_keypoints = {},
                                 HomographyRansac* spatial = nullptr) const;

  /// A reference feature: posting p of word w, w's postings at [offset(w), offset(w + 1)).
  struct Posting {
    uint32_t row, feature;
  };
  std::span<const Posting> postings() const { return {postings_, size_t(offsets_ ? offsets_[words_] : 0)}; }
  /// Where word w's postings start in postings() (w = words(): their end).
  uint64_t offset(uint32_t word) const { return offsets_ && word <= words_ ? offsets_[word] : 0; }
  /// The postings a frame feature of `word` checks: [first, second) of postings(), empty for a
  /// word of idf 0 or more than options.max_postings postings.
  std::pair<uint64_t, uint64_t> checkedRange(uint32_t word, const CheckedVoteOptions& options) const;
  /// The worth of a vote through `word` at squared distance `d2` (< maxSquaredDistance(hamming)).
  float voteValue(uint32_t word, int d2, const CheckedVoteOptions& options, bool hamming = false) const;

  uint64_t rows() const { return rows_; }
  uint32_t words() const { return words_; }

 private:
  /// build() with `base` null; extend() with the base whose rows come first.
  static std::vector<uint8_t> assemble(uint32_t vocabulary_words,
                                       const std::vector<std::span<const uint32_t>>& rows,
                                       const InvertedFile* base, const char* who);
  void checkWord(uint32_t word) const;
  uint32_t words_ = 0;
  uint64_t rows_ = 0;
  const float* idf_ = nullptr;           // per word: log(references / references holding it)
  const float* inverse_norm_ = nullptr;  // per row: 1 / |tf-idf histogram| (0: no words)
  const uint64_t* offsets_ = nullptr;    // words + 1: postings of word w at [offsets[w], offsets[w+1])
  const Posting* postings_ = nullptr;
};

}  // namespace jaguar
