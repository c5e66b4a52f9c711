// Online recognition: a camera frame -> which reference it shows and where. Two shortlists:
//  - paper (the paper's server pipeline): decode -> SIFT -> PCA -> Fisher vector -> LSH (or
//    exact) top-K;
//  - voting (the default): decode -> SIFT -> vocabulary words -> inverted-file tf-idf
//    top-K (pipeline/vocabulary.hpp), which survives clutter that swamps a global vector;
// then template matching (2-NN + ratio test, RANSAC homography) against each candidate -> the
// best verified one.
#pragma once

#include <array>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/encoding.hpp"
#include "pipeline/features.hpp"
#include "pipeline/homography_ransac.hpp"
#include "pipeline/matcher.hpp"
#include "recognition/verification.hpp"
#include "retrieval/lsh.hpp"
#include "retrieval/references.hpp"
#include "retrieval/vulkan_vocabulary.hpp"
#include "retrieval/vulkan_votes.hpp"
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
/// RecognizeOptions::objects from text: "all" is 0, else a count 1 .. kMaxObjects (throws
/// std::invalid_argument otherwise).
int parseObjects(const std::string& text);

/// One retry of a frame without a match (RetryOptions::steps).
struct RetryStep {
  double scale = 1;       ///< the frame is downscaled by this factor
  bool equalise = false;  ///< its grey levels equalised (CLAHE) before SIFT
  bool fisher = false;    ///< the paper's shortlist (Fisher vector) of the full-size frame's
                          ///< features instead of voting (scale 1, not equalised)
};

/// The shortlist: which references are verified. Defaults and how they were chosen:
/// docs/accuracy.md ("Settings").
struct ShortlistOptions {
  /// Voting on references without a vocabulary runs the paper's shortlist instead
  /// (Recognition::mode tells which ran).
  RecognitionMode mode = RecognitionMode::Voting;
  /// Candidates verified by template matching (the paper: 1); verification stops early at a
  /// candidate with VerifyOptions::enough_inliers.
  int k = 5;
  /// Voting: each frame feature's vote is checked against the reference features' descriptors
  /// in its word (InvertedFile::searchChecked); false: plain tf-idf over the words.
  bool checked_votes = true;
  /// Voting: words looked up per frame feature (the nearest and its nearest siblings).
  int word_alternatives = 1;
  CheckedVoteOptions votes;
  /// Paper: indexes with fewer references are searched exactly instead of by LSH (a
  /// cluttered frame's Fisher vector lies too far from its reference's for 15-bit hashes to
  /// agree); 0: always LSH.
  int64_t exact_search_below = 200000;
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// Verification of a candidate: 2-NN matching with the ratio test, RANSAC, then checks.
struct VerifyOptions {
  /// RANSAC inliers a candidate needs to be accepted (unrelated real covers reach 15-25 on
  /// repetitive textures: the usual 15 is too weak).
  int min_inliers = 20;
  /// A candidate with this many inliers is not second-guessed: the first candidate is
  /// verified alone, the others in one batch only when it falls short. 0: verify all k.
  int enough_inliers = 50;
  /// Lowe's ratio for the 2-NN matches.
  float ratio = 0.8f;
  /// Guided matching (pipeline/verification.hpp) of a borderline candidate (at least this many
  /// RANSAC inliers, fewer than max(min_inliers, enough_inliers)), twice at most; candidates
  /// with this many ratio-test matches (instead of min_inliers) go through RANSAC. 0: off.
  int guided_min_inliers = 8;
  GuidedMatchOptions guided;
  /// A homography must map the reference onto a plausible view (plausibleView), or the
  /// candidate counts as unverified.
  bool plausible_views = true;
  /// A borderline candidate's matches kept by its homography must reach at least this many
  /// cells of a 4 x 4 grid over the reference (inlierCells): inliers packed in a few cells are
  /// a word, shape or photo another cover shares. 0: off.
  int min_cells = 5;
  /// RANSAC reprojection threshold in frame pixels.
  double ransac_px = 5.0;
  /// Votes checked by signatures: a candidate whose vote score (Candidate::score) is below this
  /// is not matched, too few of the frame's features having voted for it to be what the frame
  /// shows. It spares frames without a match most of their matching; chosen well below every
  /// accepted candidate's score on the tuning half of the real photos (docs/accuracy.md,
  /// "Signatures"). 0: every candidate is matched.
  float min_vote_score = 0.15f;
  /// Voting: the first candidate is tried first on its checked votes (each frame feature that
  /// voted for it paired with the reference feature of its word nearest in signature or
  /// descriptor): RANSAC over these pairs gives a homography where guided_min_inliers of them
  /// agree, guided matching near it confirms it, and it is accepted with enough_inliers (or
  /// min_inliers if higher). Most frames then need no 2-NN matching; short of that,
  /// verification goes on as without it.
  bool vote_matches = true;
  void check() const;
};

/// Voting: a frame without a match is tried again (the paper's pipeline never retries) until
/// one try answers: downscaled by `scale`, then equalised (CLAHE, clip limit 2, 8x8 tiles) at
/// each of `equalised_scales`, then with the paper's shortlist of the first try's features
/// (`fisher`). SIFT's strongest features differ at another scale, and equalisation lifts dark
/// or glare-washed covers against bright clutter. A try whose frame would keep fewer than
/// `min_pixels` is skipped. A frame without a match pays for every try.
struct RetryOptions {
  double scale = 0.75;  ///< 0: no downscaled retry
  std::vector<double> equalised_scales = {1.0, 0.5};
  int64_t min_pixels = 50000;
  bool fisher = true;
  /// The tries after the first, in order.
  std::vector<RetryStep> steps() const;
  void check() const;
};

/// Frames narrower or shorter than this are refused: nothing is recognisable in them, and
/// SIFT's kernels for rows and columns that short (border segments, fused second octaves)
/// need not be made and warmed for a server.
inline constexpr int kMinFrameSide = 80;

struct RecognizeOptions {
  ShortlistOptions shortlist;
  VerifyOptions verify;
  RetryOptions retry;
  /// Frames of more pixels are downscaled to this many (aspect kept, INTER_AREA) before SIFT,
  /// as a phone's client would, and the answer's corners mapped back to the frame's pixels:
  /// the device's work, memory and set of kernels are bounded by it. 640 x 480: as accurate
  /// as the shared photos' own 800 x 600, in less time (docs/accuracy.md).
  int64_t max_frame_pixels = 640 * 480;
  /// Objects to find in the frame: 1 (the best match alone), up to N, or 0 for all (at most
  /// kMaxObjects). After a match, the frame's features inside the found objects' outlines are
  /// set aside and the rest recognised again; where that finds nothing, the frame with those
  /// outlines greyed out is tried (full size, then the retries); until nothing more is found.
  int objects = 1;
  static constexpr int kMaxObjects = 16;
  /// objects other than 1: where the greyed-out frame's tries find nothing more, the frame is
  /// tried again in object_tiles x object_tiles overlapping tiles (each 1.2 / object_tiles of
  /// its sides), each enlarged object_tile_zoom times: SIFT's feature budget and finer scales
  /// then go to an object a sixth of the frame holds (a small or flat painting). 0: off.
  int object_tiles = 2;
  double object_tile_zoom = 1.5;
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
    bool guided = false;  ///< inliers come from guided matching (VerifyOptions::guided_min_inliers)
    /// Accepted on its checked votes (VerifyOptions::vote_matches), without 2-NN matching; its
    /// inliers then come from the pairs near the votes' homography (guided is set too).
    bool by_votes = false;
    /// The reference's corners in the frame by this candidate's homography (when inliers > 0),
    /// as in Match.
    std::array<cv::Point2f, 4> corners{};
  };
  std::optional<Match> match;                     ///< empty: nothing recognised (not an error)
  /// RecognizeOptions::objects other than 1: the further objects, in the order found (each on
  /// features no earlier one claimed); `match` is the first.
  std::vector<Match> others;
  std::vector<Candidate> candidates;              ///< shortlist order
  RecognitionMode mode = RecognitionMode::Paper;  ///< the shortlist that ran
  int features = 0;                               ///< SIFT features of the frame
  int frame_width = 0, frame_height = 0;
  /// The scale the answer was found at: 1, or a retry's (RetryOptions::steps; the
  /// corners and homography are in the frame's pixels either way), and whether that retry
  /// equalised the frame.
  double scale = 1;
  bool equalised = false;
  /// Whether a retry answered (RetryOptions::steps; scale alone also reflects a frame
  /// downscaled to RecognizeOptions::max_frame_pixels).
  bool retried = false;
  /// Whether the Fisher retry answered (RetryOptions::fisher; mode is then paper).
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

  /// JPEG or PNG bytes. Throws std::invalid_argument for bytes that do not decode, or a frame
  /// under kMinFrameSide pixels a side (also after its downscaling to max_frame_pixels).
  Recognition recognize(std::span<const uint8_t> encoded, const RecognizeOptions& options = {});
  /// A decoded image (colour or grey, 8-bit).
  Recognition recognize(const cv::Mat& image, const RecognizeOptions& options = {});

  /// One retry on its own: `image` downscaled by step.scale (and equalised if step.equalise)
  /// and recognised once, with corners and homography mapped back to `image`'s pixels and
  /// `scale` set. Empty (no candidates, scale 0) when the smaller image would have fewer than
  /// options.retry.min_pixels, or step.scale is 0.
  Recognition retry(const cv::Mat& image, const RecognizeOptions& options, const RetryStep& step);
  /// The last resort of the search for further objects: `masked` (the frame with the objects
  /// found greyed out) in options.object_tiles^2 tiles enlarged object_tile_zoom times, the
  /// first answer found, in `masked`'s pixels (empty: none), each try's times added to `r`'s.
  Recognition tiled(const cv::Mat& masked, const RecognizeOptions& options, Recognition& r);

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
  using Clock = std::chrono::steady_clock;
  /// The frame's descriptors as bytes (integers 0..255: exact), for the checked votes and
  /// guided matching; made on first use.
  struct FrameBytes {
    explicit FrameBytes(const Features& f) : features(f) {}
    const cv::Mat& get();
    const Features& features;
    cv::Mat bytes;
  };
  /// Host and device time of verification (ms), summed over its batches.
  struct VerifyTimes {
    double match_ms = 0, ransac_ms = 0, device_match_ms = 0;
  };
  /// A stage's device time: its kernels' timestamp intervals (VulkanSift also reports its host
  /// total, which is not device time).
  static double deviceMs(const std::vector<StageTime>& times);

  /// The frame, downscaled first where it is over max_frame_pixels; then the tries.
  Recognition run(const cv::Mat& image, const RecognizeOptions& options, double decode_ms);
  /// A frame of `frame` pixels over max_frame_pixels, from `image` (the frame, or its reduced
  /// decode): downscaled to the largest size within the cap and run, the answer in the frame's
  /// pixels.
  Recognition downscaled(const cv::Mat& image, cv::Size frame, const RecognizeOptions& options,
                         double decode_ms);
  /// One try on extracted features: shortlist, then verification; the answer with its stage
  /// times (decode_ms and sift_ms are the caller's; `extracted`: whether the extractor's last
  /// times are these features'). `verified`: candidates these features were verified against
  /// before with these options, whose results are taken as they are.
  Recognition attempt(const Features& features, cv::Size frame, const RecognizeOptions& options,
                      double decode_ms, double sift_ms, bool extracted,
                      const std::vector<Recognition::Candidate>* verified = nullptr);
  /// RecognizeOptions::objects: after r's match, the further objects of `image` outside the
  /// outlines found so far, into r.others: each among the first try's `features` outside them,
  /// else by the retries on the image with them greyed out; their stage times add to r's.
  void findOthers(const cv::Mat& image, const Features& features, const RecognizeOptions& options,
                  Recognition& r);
  /// The shortlist of the frame's features (recognizer_shortlist.cpp): the candidates' rows,
  /// with r.candidates, r.mode and the encode and search times set, and into `votes` the
  /// checked votes it ranked (empty where it took none: the paper's shortlist, plain tf-idf).
  /// Whether `options`' checked votes are checked by the database's Hamming signatures (voting,
  /// one word a feature, an index that has them); only their scores are held to
  /// VerifyOptions::min_vote_score.
  bool votesBySignatures(const ShortlistOptions& options) const;
  std::vector<size_t> shortlist(const Features& features, FrameBytes& bytes, const ShortlistOptions& options,
                                Recognition& r, std::vector<CheckedVote>& votes);
  /// Verifies r.candidates[first, last) (recognizer_verify.cpp): their matches, inliers and
  /// corners, and r.match where one is better than the answer so far; a candidate among
  /// `verified` (the same features and options before) takes its result from there, one scoring
  /// below options.min_vote_score is skipped (attempt sets it 0 where the floor does not apply).
  /// VerifyOptions::vote_matches: whether the first candidate (rows[0]) is the answer by its
  /// checked votes (among the shortlist's `votes`) and the guided pairs near their homography;
  /// if so, r.match and its candidate are set.
  bool acceptedByVotes(const Features& features, FrameBytes& bytes, const std::vector<size_t>& rows,
                       const std::vector<CheckedVote>& votes, const VerifyOptions& options, Recognition& r,
                       VerifyTimes& spent);
  void verifyCandidates(const Features& features, FrameBytes& bytes, const std::vector<size_t>& rows,
                        size_t first, size_t last, const VerifyOptions& options, Recognition& r,
                        VerifyTimes& spent, const std::vector<Recognition::Candidate>* verified);
  /// The Fisher retry: the paper's shortlist of the first try's features; its candidates that
  /// the first try verified (`first_try`, which found nothing) are not verified again.
  Recognition fisherRetry(const Features& features, const cv::Mat& image, const RecognizeOptions& options,
                          const std::vector<Recognition::Candidate>& first_try);
  /// A downscaled (and maybe equalised) try, in `image`'s pixels; scale 0 where the smaller
  /// frame would keep fewer than options.retry.min_pixels.
  Recognition scaledRetry(const cv::Mat& image, const RecognizeOptions& options, const RetryStep& step);

  const ReferenceDatabase* database_;
  Context* context_;
  std::unique_ptr<FeatureExtractor> extractor_;
  std::unique_ptr<FisherEncoder> encoder_;
  std::unique_ptr<DescriptorMatcher> matcher_;
  std::unique_ptr<HomographyRansac> spatial_;  // the shortlist's spatial re-ranking
  // The vocabulary's and the checked votes' copies on the device (Vulkan, where they fit the
  // device's bindings; else the host does that part).
  std::unique_ptr<VulkanVocabulary> device_vocabulary_;
  std::unique_ptr<VulkanCheckedVotes> device_votes_;
  double votes_device_ms_ = 0;  // the last shortlist's device votes
  void copyToDevice();
  LshIndex lsh_;
  // When LSH finds fewer than k candidates (small or sparse indexes); made on first use, since
  // it reads every vector and a server makes one recognizer per pipeline.
  std::unique_ptr<CpuExactSearch> exact_;
  // Every reference's descriptor bytes, for the checked votes (looked up from several threads,
  // once per posting); made on first use of voting, dropped by setDatabase.
  std::vector<const uint8_t*> descriptor_rows_;
  std::vector<const uint64_t*> signature_rows_;  // as descriptor_rows_, for the signatures
};

}  // namespace jaguar
