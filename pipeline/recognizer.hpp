// Online recognition: a camera frame -> which reference it shows and where. Two shortlists:
//  - paper (the paper's server pipeline): decode -> SIFT -> PCA -> Fisher vector -> LSH (or
//    exact) top-K;
//  - voting (the default, issue 9): decode -> SIFT -> vocabulary words -> inverted-file tf-idf
//    top-K (pipeline/vocabulary.hpp), which survives clutter that swamps a global vector;
// then template matching (2-NN + ratio test, RANSAC homography) against each candidate -> the
// best verified one.
#pragma once

#include <array>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/encoding.hpp"
#include "pipeline/features.hpp"
#include "pipeline/lsh.hpp"
#include "pipeline/matcher.hpp"
#include "pipeline/references.hpp"
#include "pipeline/verification.hpp"
#include "runtime/context.hpp"

namespace jaguar {

/// How candidates are shortlisted.
enum class RecognitionMode {
  Paper,   ///< Fisher vector, LSH or exact nearest neighbours (the paper)
  Voting,  ///< descriptor-level voting in the inverted file (needs the index's vocabulary)
};
/// "paper" / "voting".
const char* modeName(RecognitionMode mode);
/// Throws std::invalid_argument for anything but "paper" or "voting".
RecognitionMode parseMode(const std::string& name);

/// One retry of a frame without a match (RecognizeOptions::retries).
struct RetryStep {
  double scale = 1;       ///< the frame is downscaled by this factor
  bool equalise = false;  ///< its grey levels equalised (CLAHE) before SIFT
  bool fisher = false;    ///< the paper's shortlist (Fisher vector) of the full-size frame's
                          ///< features instead of voting (scale 1, not equalised)
};

struct RecognizeOptions {
  /// Voting on references without a vocabulary runs the paper's shortlist instead
  /// (Recognition::mode tells which ran).
  RecognitionMode mode = RecognitionMode::Voting;
  /// Candidates from the shortlist verified by template matching (the paper: 1, up to 10). 5
  /// by default: with voting, top-1 on queries/smvs at 400x533 among 11,649 references (4
  /// tilted views each) was 89.5% at K = 1, 93.0% at K = 5 and 93.0% at K = 10 (synthetic
  /// against 10k covers: 95.2 / 97.8 / 98.5%); verification stops at the first candidate with
  /// enough_inliers, so a frame recognised at rank 1 costs one.
  int k = 5;
  /// RANSAC inliers a candidate needs to be accepted. 20 by default: on generated covers
  /// (tests/index_builder/test_recognizer.cpp) a true reference gave at least 150 and an
  /// unrelated one at most 11; ../shared/BASELINE.md saw unrelated real pairs reach 15-25 on
  /// repetitive textures, so the usual 15 is too weak. Real photos: issue 7's evaluation.
  int min_inliers = 20;
  /// Voting: each frame feature's vote is checked against the reference features' descriptors
  /// in its words (InvertedFile::searchChecked); false: plain tf-idf over the words.
  bool checked_votes = true;
  /// Voting: words looked up per frame feature (the nearest and its nearest siblings).
  int word_alternatives = 1;
  CheckedVoteOptions votes;
  /// Verification stops at the first candidate (in shortlist order) with this many inliers:
  /// the first candidate is verified alone, the rest in one batch only when it falls short.
  /// 0: verify all k. 50 by default: wrong candidates stayed below 20 (min_inliers) in
  /// jaguar-eval on every query set, so a candidate with 50 is not worth second-guessing.
  int enough_inliers = 50;
  /// Lowe's ratio for the 2-NN matches.
  float ratio = 0.8f;
  /// Guided matching (pipeline/verification.hpp): a borderline candidate (RANSAC inliers at
  /// least this many, but fewer than max(min_inliers, enough_inliers)) is matched again by
  /// position (frame keypoints near the reference keypoints its homography projects, by
  /// descriptor distance, no ratio test), then RANSAC again, twice at most; it keeps the larger
  /// inlier count. Candidates with this many ratio-test matches (instead of min_inliers) go
  /// through RANSAC. 0: off. With plausible_views and min_cells: synthetic queries +1.8 / +1.1 /
  /// +0.2 points at 200x267 / 300x400 / 400x533 (K = 5), paintings +5 at 200x267, and no wrong
  /// answer added on any set (README "Datasets, evaluation"); without min_cells it added some.
  int guided_min_inliers = 8;
  /// A candidate's homography must map the reference onto a plausible view (in front of the
  /// camera, convex, not mirrored: plausibleView), or the candidate counts as unverified
  /// (inliers 0).
  bool plausible_views = true;
  /// A borderline candidate's ratio-test matches kept by its final homography must reach at
  /// least this many cells of a 4 x 4 grid over the reference (inlierCells), or it counts as
  /// unverified (inliers 0): inliers packed in a few cells are a word, shape or photo that
  /// another cover shares. 0: off. Synthetic validation set, 400x533, K = 10: no wrong answer
  /// with it, 7 with guided matching and plausible views alone, 3 with none of the three, 2
  /// with 4 cells.
  int min_cells = 5;
  GuidedMatchOptions guided;
  /// RANSAC reprojection threshold in frame pixels.
  double ransac_px = 5.0;
  /// Indexes with fewer references are searched exactly instead of by LSH. On real query
  /// photos a frame's Fisher vector lies far from its reference's (squared distance 1.0-1.3 of
  /// at most 4: clutter), where 15-bit hyperplane LSH almost never shares a bucket: at 11,649
  /// references LSH gave 11% top-1 on queries/smvs and 4.6% on synthetic queries where exact
  /// search gave 47.7% (jaguar-eval --exact). Exact search costs ~9 ms per query at 10k on a
  /// CPU core (jaguar-bench search), so it is the default up to 200k; 0: always LSH.
  int64_t exact_search_below = 200000;
  /// Voting: a frame without a match is tried again (the paper's pipeline never retries) until
  /// one try answers: first downscaled by retry_scale (0: not), then with its grey levels
  /// equalised (CLAHE, clip limit 2, 8x8 tiles) at each of equalised_retry_scales in turn. A
  /// try is skipped when its frame would keep fewer than retry_min_pixels. SIFT's 1000 strongest
  /// features differ at another scale, and equalisation lifts dark or glare-washed covers
  /// against bright clutter: on queries/smvs, of the 10 frames missed at 400x533 without
  /// retries (K = 5), 1 was found at 0.75x, 3 more equalised at 1x and 2 more at 0.5x
  /// (jaguar-eval --retry-scale, --equalised-retry-scales; README "Datasets, evaluation" for
  /// the gains on every set). A frame without a match pays for every try: at 400x533, 1 +
  /// 0.56 + 1 + 0.25 times the pixels of one recognition; at 300x400 and below, 1 + 0.56 + 1.
  double retry_scale = 0.75;
  std::vector<double> equalised_retry_scales = {1.0, 0.5};
  int64_t retry_min_pixels = 50000;
  /// Voting: a frame that none of the tries above answers has the paper's shortlist (Fisher
  /// vector, exact search or LSH) of its full-size features verified too, as the last try (no
  /// SIFT again: the first try's features; Recognition::mode is then paper). Voting's shortlist
  /// loses some covers with little texture among clutter that the global vector still ranks. At
  /// 400x533 against 10k covers (K = 5) it found 3 of the 8 synthetic queries every voting try
  /// missed (98.5 -> 99.1%), but none of the 8 of the generator's next 600 (a validation set)
  /// and none on the real sets; it answered no frame wrongly (README "Datasets, evaluation").
  /// Its cost, for frames without a match only: encoding, search and k more verifications.
  bool fisher_retry = true;
  /// Frames of more pixels are downscaled to this many (aspect kept, INTER_AREA) before SIFT,
  /// as a phone's client would, and the answer's corners mapped back to the frame's pixels:
  /// the device's work, memory and set of kernels are bounded by it. 640 x 480 by default: on
  /// the shared photos (800 x 600) recognition at 640 x 480 is as accurate as at their own
  /// size, for about half the time (docs/accuracy.md).
  int64_t max_frame_pixels = 640 * 480;
  /// The retries in the order they are tried.
  std::vector<RetryStep> retries() const;
  /// These options with every retry off: the first try alone.
  RecognizeOptions withoutRetries() const;
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// The answer for one frame.
struct Recognition {
  struct Match {
    size_t row = 0;  ///< the reference's row in the database
    std::string id, name;
    std::array<cv::Point2f, 4> corners;  ///< the reference's corners (top-left, top-right,
                                         ///< bottom-right, bottom-left) in frame pixels
    int width = 0, height = 0;           ///< the reference's size in pixels
    int inliers = 0;
    std::string metadata;    ///< the reference's (ReferenceInfo::metadata)
    cv::Matx33d homography;  ///< reference pixels -> frame pixels
  };
  struct Candidate {
    size_t row = 0;
    std::string id;
    float distance = 0;   ///< paper mode: squared L2 between Fisher vectors
    float score = 0;      ///< voting mode: the reference's vote score (higher is better)
    int matches = 0;      ///< ratio-test matches
    int inliers = 0;      ///< RANSAC inliers (0 when there were too few matches to try)
    bool guided = false;  ///< inliers come from guided matching (RecognizeOptions::guided_min_inliers)
    /// The reference's corners in the frame by this candidate's homography (when inliers > 0),
    /// as in Match.
    std::array<cv::Point2f, 4> corners{};
  };
  std::optional<Match> match;                     ///< empty: nothing recognised (not an error)
  std::vector<Candidate> candidates;              ///< shortlist order
  RecognitionMode mode = RecognitionMode::Paper;  ///< the shortlist that ran
  int features = 0;                               ///< SIFT features of the frame
  int frame_width = 0, frame_height = 0;
  /// The scale the answer was found at: 1, or a retry's (RecognizeOptions::retries; the
  /// corners and homography are in the frame's pixels either way), and whether that retry
  /// equalised the frame.
  double scale = 1;
  bool equalised = false;
  /// Whether the Fisher retry answered (RecognizeOptions::fisher_retry; mode is then paper).
  bool fisher = false;
  /// Per stage (ms, host clock): decode, sift, encode (PCA + FV; voting: the words), search,
  /// match, ransac, total.
  std::vector<StageTime> times;
  /// Vulkan backend: the device's share of sift, encode and match (sums of their kernels'
  /// timestamp intervals), inside the host times above. Empty on the CPU backend.
  std::vector<StageTime> device_times;
};

/// Makes, on every core at once, the kernels that the context's pipeline cache file lists (an
/// earlier run's: Context::preloadKernels over the embedded shaders): a warm start then finds
/// them made. Returns how many.
size_t preloadListedKernels(Context& context);

/// Not thread-safe: one recognize() at a time (the server runs one per in-flight pipeline).
class Recognizer {
 public:
  /// `context` null: the CPU backend (OpenCV SIFT, Eigen, OpenCV matcher); otherwise every
  /// stage that has one runs on the device. The extractor must be compatible with the model's
  /// training features (requireCompatible, with `policy`). `database` must outlive this.
  Recognizer(const ReferenceDatabase& database, Context* context,
             ExtractorPolicy policy = ExtractorPolicy::RequireSame);
  ~Recognizer();

  /// JPEG or PNG bytes. Throws std::invalid_argument for bytes that do not decode.
  Recognition recognize(std::span<const uint8_t> encoded, const RecognizeOptions& options = {});
  /// A decoded image (colour or grey, 8-bit).
  Recognition recognize(const cv::Mat& image, const RecognizeOptions& options = {});

  /// One retry on its own: `image` downscaled by step.scale (and equalised if step.equalise)
  /// and recognised once, with corners and homography mapped back to `image`'s pixels and
  /// `scale` set. Empty (no candidates, scale 0) when the smaller image would have fewer than
  /// options.retry_min_pixels, or step.scale is 0.
  Recognition retry(const cv::Mat& image, const RecognizeOptions& options, const RetryStep& step);

  /// Recognise against other references with the same encoding model (an updated index),
  /// keeping the device buffers and pipelines. Throws std::invalid_argument for another model.
  /// `database` must outlive this.
  void setDatabase(const ReferenceDatabase& database);
  const ReferenceDatabase& database() const { return *database_; }

  /// The stages, for making references compatible with the database (the server's updates).
  FeatureExtractor& extractor() { return *extractor_; }
  FisherEncoder& encoder() { return *encoder_; }

  std::string backend() const;

  /// Makes every device kernel that recognising frames of up to options.max_frame_pixels can
  /// use, and runs each once (CPU drivers compile at the first dispatch), on generated frames:
  /// afterwards no frame size compiles anything (Context::pipelinesCreated stays). Recognizers
  /// of one context warming up at once share the work: this one takes share `part` of
  /// `parts`. The CPU backend runs a recognition or two. `progress` (optional) hears each step.
  void warmUp(const RecognizeOptions& options, int part = 0, int parts = 1,
              const std::function<void(int done, int total)>& progress = {});

 private:
  Recognition run(const cv::Mat& image, const RecognizeOptions& options, double decode_ms);
  /// One try. `features`, when given: used instead of extracting when it holds some (their SIFT
  /// time then counts 0), else set to the extracted ones.
  Recognition once(const cv::Mat& image, const RecognizeOptions& options, double decode_ms,
                   std::optional<Features>* features = nullptr);
  /// retry() with options and step already checked; `features`: as in once(), for a Fisher
  /// step (the full-size frame's).
  Recognition retryChecked(const cv::Mat& image, const RecognizeOptions& options, const RetryStep& step,
                           std::optional<Features>* features = nullptr);

  const ReferenceDatabase* database_;
  Context* context_;
  std::unique_ptr<FeatureExtractor> extractor_;
  std::unique_ptr<FisherEncoder> encoder_;
  std::unique_ptr<DescriptorMatcher> matcher_;
  LshIndex lsh_;
  // When LSH finds fewer than k candidates (small or sparse indexes); made on first use, since
  // it reads every vector and a server makes one recognizer per pipeline.
  std::unique_ptr<CpuExactSearch> exact_;
  // Every reference's descriptor bytes, for the checked votes (looked up from several threads,
  // once per posting); made on first use of voting, dropped by setDatabase.
  std::vector<const uint8_t*> descriptor_rows_;
};

}  // namespace jaguar
