#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "index_builder/builder.hpp"
#include "recognition/recognizer.hpp"
#include "retrieval/vulkan_votes.hpp"
#include "tests/support/generated_index.hpp"
#include "tests/support/vulkan_test.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar {
namespace {

synth::TextureOptions cover(uint64_t seed) { return test::coverTexture(seed, 300, 400, 150); }

// The answer's corners within 3 px of where the true homography takes a 300 x 400 cover's, in
// the pixels the recognizer found them in: a frame downscaled before SIFT (scale < 1) has its
// corners mapped back, their error grown by 1 / scale.
void expectCornersNear(const Recognition::Match& match, const cv::Matx33d& truth, const std::string& what,
                       double scale = 1.0) {
  const cv::Point2d corners[4] = {{-0.5, -0.5}, {299.5, -0.5}, {299.5, 399.5}, {-0.5, 399.5}};
  for (int c = 0; c < 4; ++c) {
    const cv::Point2d want = synth::applyHomography(truth, corners[c]);
    const cv::Point2f got = match.corners[size_t(c)];
    EXPECT_LT(std::hypot(got.x - want.x, got.y - want.y), 3.0 / std::min(scale, 1.0)) << what << ", corner " << c;
  }
}

constexpr int kCovers = 8;
constexpr uint64_t kFirstSeed = 500;

// One index of generated covers for the whole suite (building it is the slow part).
class RecognizerTest : public test::VulkanTest {
 protected:
  static void SetUpTestSuite() {
    dir = std::filesystem::temp_directory_path() / ("jaguar_recognizer_" + std::to_string(::getpid()));
    index = std::make_unique<IndexFile>(test::writeGeneratedIndex(dir, kCovers, kFirstSeed, cover));
  }
  static void TearDownTestSuite() {
    index.reset();
    std::filesystem::remove_all(dir);
  }

  // A photo-like view of cover `seed` and where its corners land.
  static synth::WarpedPair photo(uint64_t seed, uint64_t warp_seed) {
    synth::WarpOptions warp;
    warp.min_scale = 0.7;
    warp.max_scale = 1.3;
    warp.seed = warp_seed;
    synth::Degradation d;
    d.noise_sigma = 2.0;
    return synth::makeWarpedPair(cover(seed), warp, d);
  }

  // Recognises views of every cover; returns the fewest inliers of a correct answer (and into
  // `by_votes` how many were accepted on their votes).
  static int expectEveryCoverRecognised(Recognizer& recognizer, const RecognizeOptions& options = {},
                                        int* by_votes = nullptr) {
    int fewest = 1 << 30;
    if (by_votes) *by_votes = 0;
    for (int i = 0; i < kCovers; ++i) {
      const synth::WarpedPair pair = photo(kFirstSeed + uint64_t(i), 900 + uint64_t(i));
      const Recognition r = recognizer.recognize(pair.query, options);
      if (!r.match) {
        ADD_FAILURE() << "cover " << i << " not recognised (" << r.features << " features)";
        continue;
      }
      EXPECT_EQ(r.match->id, "cover" + std::to_string(i));
      EXPECT_EQ(r.match->width, 300);
      EXPECT_EQ(r.match->height, 400);
      expectCornersNear(*r.match, pair.H, "cover " + std::to_string(i));
      fewest = std::min(fewest, r.match->inliers);
      EXPECT_EQ(r.times.back().label, "total");
      if (by_votes && r.candidates.at(0).by_votes) ++*by_votes;
    }
    return fewest;
  }

  static inline std::filesystem::path dir;
  static inline std::unique_ptr<IndexFile> index;
};

TEST_F(RecognizerTest, CpuRecognisesWarpedViewsWithCornersWithinThreePixels) {
  Recognizer recognizer(*index, nullptr);
  EXPECT_EQ(recognizer.backend(), "cpu");
  int by_votes = 0;
  const int fewest = expectEveryCoverRecognised(recognizer, {}, &by_votes);  // exact search (a small index)
  EXPECT_GE(fewest, 2 * RecognizeOptions{}.verify.min_inliers) << "the threshold leaves little margin";
  std::printf("fewest inliers of a correct answer: %d\n", fewest);
  // VerifyOptions::vote_matches: these clear views are accepted on their votes, the corners as
  // near; without it, the 2-NN matching answers them all alike.
  EXPECT_EQ(by_votes, kCovers);
  RecognizeOptions matched;
  matched.verify.vote_matches = false;
  expectEveryCoverRecognised(recognizer, matched, &by_votes);
  EXPECT_EQ(by_votes, 0);
  RecognizeOptions lsh;
  lsh.shortlist.exact_search_below = 0;
  expectEveryCoverRecognised(recognizer, lsh);
}

TEST_F(RecognizerTest, DeviceVotesAreTheCpuVotes) {
  const InvertedFile* inverted = index->invertedFile();
  const Vocabulary* vocabulary = index->vocabulary();
  ASSERT_TRUE(inverted && vocabulary);
  ASSERT_FALSE(index->signatures(0).empty()) << "a new index holds the votes' signatures";
  ASSERT_TRUE(VulkanCheckedVotes::fits(context().device(), *index));
  for (const bool by_signatures : {true, false}) {
    SCOPED_TRACE(by_signatures ? "checked by signatures" : "checked by descriptors");
    VulkanCheckedVotes device(context(), *index, 0, by_signatures);
    EXPECT_EQ(device.bySignatures(), by_signatures);
    EXPECT_EQ(device.pieces(), 1u);
    EXPECT_EQ(device.postingPieces(), 1u);
    // The descriptors in pieces of about two references, the postings in pieces of whole words:
    // one dispatch per pair. By signatures, those of about two references' postings (16 bytes a
    // posting with its signature) and one piece of every row.
    const uint64_t per = by_signatures ? 16 : 128;
    VulkanCheckedVotes pieces(context(), *index, index->keypoints(0).size() * per * 2, by_signatures);
    if (by_signatures) {
      EXPECT_EQ(pieces.pieces(), 1u);
      EXPECT_GE(pieces.postingPieces(), 3u);
    } else {
      EXPECT_GE(pieces.pieces(), 3u);
    }
    OpenCvSift sift(index->model().features.sift);
    CheckedVoteOptions options;
    const auto cpuVotes = [&](const cv::Mat& bytes, std::span<const uint32_t> words,
                              std::span<const uint64_t> signatures) {
      return inverted->checkedVotes(
          bytes, words, [&](uint32_t row) { return index->descriptors(row).data; }, options,
          by_signatures ? signatures : std::span<const uint64_t>{},
          by_signatures ? SignatureRows([&](uint32_t row) { return index->signatures(row).data(); })
                        : SignatureRows());
    };
    size_t votes = 0;
    for (int i = 0; i < 4; ++i) {
      const Features f = sift.extract(photo(kFirstSeed + uint64_t(i), 11 + uint64_t(i)).query);
      cv::Mat bytes;
      f.descriptors.convertTo(bytes, CV_8U);
      const std::vector<uint32_t> words = vocabulary->quantize(bytes);
      const std::vector<uint64_t> signatures = vocabulary->signatures(bytes, words);
      const std::vector<CheckedVote> cpu = cpuVotes(bytes, words, signatures);
      EXPECT_EQ(device.collect(bytes, words, options, signatures), cpu) << "photo " << i;
      EXPECT_EQ(pieces.collect(bytes, words, options, signatures), cpu) << "photo " << i << ", in pieces";
      votes += cpu.size();
    }
    EXPECT_GT(votes, 200u);  // the comparison is of real votes
    // Fewer, nearer votes.
    options.max_distance = 120;
    options.max_hamming = 12;
    const Features f = sift.extract(photo(kFirstSeed, 3).query);
    cv::Mat bytes;
    f.descriptors.convertTo(bytes, CV_8U);
    const std::vector<uint32_t> words = vocabulary->quantize(bytes);
    const std::vector<uint64_t> signatures = vocabulary->signatures(bytes, words);
    const std::vector<CheckedVote> nearer = cpuVotes(bytes, words, signatures);
    EXPECT_EQ(device.collect(bytes, words, options, signatures), nearer);
    EXPECT_LT(nearer.size(), votes / 4);
    EXPECT_THROW(device.collect(bytes, std::span<const uint32_t>(words).first(1), options, signatures),
                 std::invalid_argument);
    if (by_signatures) {
      EXPECT_THROW(device.collect(bytes, words, options, std::span<const uint64_t>(signatures).first(1)),
                   std::invalid_argument);
    }
  }
}

TEST_F(RecognizerTest, VulkanRecognisesThemToo) {
  // The index was built with OpenCV's SIFT: using VulkanSift's descriptors must be explicit.
  EXPECT_THROW(Recognizer(*index, &context()), std::invalid_argument);
  Recognizer recognizer(*index, &context(), ExtractorPolicy::AllowOther);
  EXPECT_EQ(recognizer.backend(), "vulkan");
  expectEveryCoverRecognised(recognizer);
  // The device's share of each device stage, within that stage's host time: SIFT and matching,
  // the Fisher vector in paper mode, or in voting the words and the spatial re-ranking. (With
  // VerifyOptions::vote_matches, a frame accepted on its votes runs no device matching: below.)
  RecognizeOptions matched;
  matched.verify.vote_matches = false;
  RecognizeOptions paper;
  paper.shortlist.mode = RecognitionMode::Paper;
  for (const RecognizeOptions& o : {matched, paper}) {
    const Recognition r = recognizer.recognize(photo(kFirstSeed, 5).query, o);
    std::vector<std::string> labels;
    for (const StageTime& d : r.device_times) labels.push_back(d.label);
    EXPECT_EQ(labels, o.shortlist.mode == RecognitionMode::Paper
                          ? (std::vector<std::string>{"sift", "encode", "match"})
                          : (std::vector<std::string>{"sift", "encode", "search", "match"}));
    for (const StageTime& d : r.device_times) {
      const auto host = std::find_if(r.times.begin(), r.times.end(),
                                     [&](const StageTime& t) { return t.label == d.label; });
      ASSERT_NE(host, r.times.end()) << d.label;
      EXPECT_GT(d.ms, 0.0) << d.label;
      EXPECT_LE(d.ms, host->ms + 0.5) << d.label;
    }
  }
  EXPECT_TRUE(Recognizer(*index, nullptr).recognize(photo(kFirstSeed, 5).query).device_times.empty());
  const Recognition by_votes = recognizer.recognize(photo(kFirstSeed, 5).query);
  ASSERT_TRUE(by_votes.match);
  EXPECT_TRUE(by_votes.candidates.at(0).guided);  // accepted on its votes, its pairs found near them
  for (const StageTime& d : by_votes.device_times) {
    if (d.label == "match") {
      EXPECT_EQ(d.ms, 0.0) << "no 2-NN matching on the device";
    }
  }
}

// After warmUp no frame size makes a kernel: frames of many sizes and shapes (odd ones
// among them, and one over max_frame_pixels, which is downscaled first) are recognised with
// their corners in the frame's pixels, and the context's count of pipelines stays.
TEST_F(RecognizerTest, AfterTheWarmUpNoFrameSizeMakesAKernel) {
  Recognizer recognizer(*index, &context(), ExtractorPolicy::AllowOther);
  RecognizeOptions o;
  o.max_frame_pixels = 640 * 480;
  recognizer.warmUp(o);
  const uint64_t warm = context().pipelinesCreated();
  EXPECT_GT(warm, 40u);
  const std::vector<cv::Size> sizes = {{300, 400}, {400, 300}, {240, 427}, {427, 240}, {333, 333},
                                       {517, 389}, {250, 301}, {640, 480}, {480, 640}, {960, 1280}};
  for (size_t i = 0; i < sizes.size(); ++i) {
    const uint64_t seed = kFirstSeed + i % kCovers;
    const synth::WarpedPair pair = photo(seed, 40 + i);
    cv::Matx33d to_frame;
    const cv::Mat frame = test::fitIntoFrame(pair.query, sizes[i], to_frame);
    const std::string what = std::to_string(frame.cols) + "x" + std::to_string(frame.rows);
    const Recognition r = recognizer.recognize(frame, o);
    ASSERT_TRUE(r.match) << what;
    EXPECT_EQ(r.match->id, "cover" + std::to_string(seed - kFirstSeed)) << what;
    EXPECT_EQ(r.frame_width, frame.cols);
    if (frame.total() > size_t(o.max_frame_pixels)) {
      EXPECT_LT(r.scale, 0.8) << what << ": downscaled first";
    }
    expectCornersNear(*r.match, to_frame * pair.H, what, r.scale);
    EXPECT_EQ(context().pipelinesCreated(), warm) << what;
  }
  // Frames no cover fits well in: the narrowest and shortest recognised, and strips.
  for (const cv::Size size : {cv::Size(80, 500), cv::Size(500, 80), cv::Size(80, 80), cv::Size(1200, 300)}) {
    cv::Matx33d to_frame;
    recognizer.recognize(test::fitIntoFrame(photo(kFirstSeed, 3).query, size, to_frame), o);
    EXPECT_EQ(context().pipelinesCreated(), warm) << size;
  }
  // Narrower ones are refused, with the reason (a strip too narrow to downscale too).
  for (const cv::Size size : {cv::Size(79, 500), cv::Size(500, 40), cv::Size(4000, 81)}) {
    cv::Matx33d to_frame;
    try {
      recognizer.recognize(test::fitIntoFrame(photo(kFirstSeed, 3).query, size, to_frame), o);
      ADD_FAILURE() << size << " was recognised";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("80 pixels"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(context().pipelinesCreated(), warm);
}

// A phone's large JPEG goes through the reduced decode (recognition/frame_decode.hpp): its
// answer is in the frame's own pixels, as a decoded frame's is, on both backends.
TEST_F(RecognizerTest, ALargeJpegIsAnsweredInItsOwnPixels) {
  RecognizeOptions o;
  o.max_frame_pixels = 640 * 480;
  for (const bool device : {false, true}) {
    Recognizer recognizer(*index, device ? &context() : nullptr, ExtractorPolicy::AllowOther);
    for (const cv::Size size : {cv::Size(1280, 960), cv::Size(1080, 1920), cv::Size(1281, 961)}) {
      const synth::WarpedPair pair = photo(kFirstSeed + 3, 70);
      cv::Matx33d to_frame;
      const cv::Mat frame = test::fitIntoFrame(pair.query, size, to_frame);
      std::vector<uint8_t> jpeg;
      ASSERT_TRUE(cv::imencode(".jpg", frame, jpeg, {cv::IMWRITE_JPEG_QUALITY, 95}));
      const std::string what =
          std::to_string(size.width) + "x" + std::to_string(size.height) + (device ? " vulkan" : " cpu");
      const Recognition r = recognizer.recognize(jpeg, o);
      ASSERT_TRUE(r.match) << what;
      EXPECT_EQ(r.match->id, "cover3") << what;
      EXPECT_EQ(r.frame_width, size.width) << what;
      EXPECT_EQ(r.frame_height, size.height) << what;
      EXPECT_NEAR(r.scale, std::sqrt(double(o.max_frame_pixels) / size.area()), 0.01) << what;
      expectCornersNear(*r.match, to_frame * pair.H, what, r.scale);
    }
  }
}

// Several covers in one frame: objects = 0 finds every one, each with its own corners, none
// twice; objects = 1 is the one-object answer; objects = 2 stops at two. Both backends.
TEST_F(RecognizerTest, EveryObjectInTheFrameIsFound) {
  const std::vector<uint64_t> seeds = {kFirstSeed + 1, kFirstSeed + 4, kFirstSeed + 6};
  std::vector<cv::Mat> covers;
  for (uint64_t s : seeds) covers.push_back(synth::makeTexturedImage(cover(s)));
  synth::ComposeOptions compose;
  compose.degradation.noise_sigma = 2.0;
  const synth::ComposedFrame frame = synth::composeFrame(covers, {}, compose, 7);
  Recognizer cpu(*index, nullptr), vulkan(*index, &context(), ExtractorPolicy::AllowOther);
  for (Recognizer* recognizer : {&cpu, &vulkan}) {
    SCOPED_TRACE(recognizer->backend());
    RecognizeOptions all;
    all.objects = 0;
    const Recognition r = recognizer->recognize(frame.image, all);
    ASSERT_TRUE(r.match);
    std::vector<Recognition::Match> found = {*r.match};
    found.insert(found.end(), r.others.begin(), r.others.end());
    ASSERT_EQ(found.size(), seeds.size());
    std::set<std::string> ids;
    for (const Recognition::Match& m : found) {
      ids.insert(m.id);
      const size_t i = size_t(std::find(seeds.begin(), seeds.end(), kFirstSeed + std::stoul(m.id.substr(5))) -
                              seeds.begin());
      ASSERT_LT(i, seeds.size()) << m.id << " is not in the frame";
      expectCornersNear(m, frame.H[i], m.id);
      EXPECT_GE(m.inliers, all.verify.min_inliers);
    }
    EXPECT_EQ(ids.size(), seeds.size()) << "an object reported twice";
    EXPECT_EQ(r.times.back().label, "total");

    const Recognition one = recognizer->recognize(frame.image);
    ASSERT_TRUE(one.match);
    EXPECT_TRUE(one.others.empty());
    EXPECT_EQ(one.match->id, r.match->id) << "the first object is the one-object answer";
    RecognizeOptions two;
    two.objects = 2;
    EXPECT_EQ(recognizer->recognize(frame.image, two).others.size(), 1u);
  }
  RecognizeOptions bad;
  bad.objects = RecognizeOptions::kMaxObjects + 1;
  EXPECT_THROW(cpu.recognize(frame.image, bad), std::invalid_argument);
}

// The tiles of the search for further objects: a cover in one corner of a frame three times
// its size (grey elsewhere) is found in the last tile, enlarged, its corners in the frame's
// pixels.
TEST_F(RecognizerTest, ATileFindsACornersCoverInTheFramesPixels) {
  const synth::WarpedPair pair = photo(kFirstSeed + 3, 21);
  cv::Mat frame(pair.query.rows * 3, pair.query.cols * 3, pair.query.type(), cv::Scalar::all(128));
  const cv::Point at(frame.cols - pair.query.cols, frame.rows - pair.query.rows);  // bottom right
  pair.query.copyTo(frame(cv::Rect(at, pair.query.size())));
  const cv::Matx33d shift(1, 0, at.x, 0, 1, at.y, 0, 0, 1);
  Recognizer recognizer(*index, nullptr);
  RecognizeOptions o;
  o.objects = 0;
  for (const int tiles : {2, 3}) {
    o.object_tiles = tiles;
    Recognition times;
    const Recognition r = recognizer.tiled(frame, o, times);
    ASSERT_TRUE(r.match) << tiles << " tiles";
    EXPECT_EQ(r.match->id, "cover3");
    EXPECT_EQ(r.frame_width, frame.cols);
    expectCornersNear(*r.match, shift * pair.H, std::to_string(tiles) + " tiles");
  }
  o.object_tiles = 1;
  EXPECT_THROW(o.check(), std::invalid_argument);
  o.object_tiles = 2;
  o.object_tile_zoom = 0.5;
  EXPECT_THROW(o.check(), std::invalid_argument);
}

TEST_F(RecognizerTest, AnObjectNotInTheIndexIsNoMatch) {
  Recognizer recognizer(*index, nullptr);
  RecognizeOptions all;
  all.shortlist.k = kCovers;  // verify every reference: none may pass
  int most = 0;
  for (uint64_t seed : {700u, 701u, 702u}) {
    const Recognition r = recognizer.recognize(photo(seed, seed).query, all);
    EXPECT_FALSE(r.match) << "cover " << seed << " matched " << r.match->id << " with " << r.match->inliers;
    EXPECT_EQ(r.candidates.size(), size_t(kCovers));
    for (const auto& c : r.candidates) most = std::max(most, c.inliers);
  }
  EXPECT_LT(most, RecognizeOptions{}.verify.min_inliers);
  std::printf("most inliers of an unrelated reference: %d\n", most);
  // A flat frame has no features: no candidates, no match, no error.
  const Recognition flat = recognizer.recognize(cv::Mat(300, 300, CV_8UC3, cv::Scalar(40, 80, 120)));
  EXPECT_FALSE(flat.match);
  EXPECT_EQ(flat.features, 0);
}

// RecognizeOptions::retries: a downscaled (and an equalised) try answers in the frame's
// pixels, and a frame without a match pays for every try.
TEST_F(RecognizerTest, TheRetriesAnswerInTheFramesPixels) {
  Recognizer recognizer(*index, nullptr);
  const synth::WarpedPair pair = photo(kFirstSeed + 1, 77);
  RecognizeOptions o;
  ASSERT_GT(o.retry.scale, 0);  // both on by default
  ASSERT_FALSE(o.retry.equalised_scales.empty());
  const std::vector<RetryStep> steps = o.retry.steps();
  ASSERT_EQ(steps.size(), 4u);
  EXPECT_FALSE(steps[0].equalise);
  EXPECT_TRUE(steps[1].equalise);
  EXPECT_TRUE(steps[2].equalise);
  EXPECT_TRUE(steps[3].fisher);  // last, at full size
  EXPECT_EQ(steps[3].scale, 1.0);
  for (size_t i = 0; i < 3; ++i) EXPECT_FALSE(steps[i].fisher);
  o.retry.min_pixels = 256;
  const Recognition full = recognizer.recognize(pair.query, o);
  ASSERT_TRUE(full.match);
  EXPECT_EQ(full.scale, 1.0);  // found at once: no retry
  EXPECT_FALSE(full.equalised);
  EXPECT_FALSE(full.retried);
  for (const RetryStep& step : steps) {
    const Recognition again = recognizer.retry(pair.query, o, step);
    ASSERT_TRUE(again.match) << step.scale;
    EXPECT_EQ(again.match->id, full.match->id);
    EXPECT_NEAR(again.scale, step.scale, 0.01);
    EXPECT_EQ(again.equalised, step.equalise);
    EXPECT_EQ(again.mode, step.fisher ? RecognitionMode::Paper : RecognitionMode::Voting);
    EXPECT_EQ(again.fisher, step.fisher);
    EXPECT_EQ(again.frame_width, pair.query.cols);
    for (size_t c = 0; c < 4; ++c) {
      const cv::Point2f a = full.match->corners[c], b = again.match->corners[c];
      EXPECT_LT(std::hypot(a.x - b.x, a.y - b.y), 3.0) << "scale " << step.scale << ", corner " << c;
    }
    const cv::Point2d tl = synth::applyHomography(again.match->homography, {-0.5, -0.5});
    EXPECT_LT(std::hypot(tl.x - again.match->corners[0].x, tl.y - again.match->corners[0].y), 0.01);
  }
  // Too small to retry, or off: nothing.
  RecognizeOptions small = o;
  small.retry.min_pixels = int64_t(pair.query.total()) + 1;
  for (const RetryStep& step : steps)
    EXPECT_EQ(recognizer.retry(pair.query, small, step).scale, step.fisher ? 1.0 : 0.0);  // Fisher: full size
  EXPECT_EQ(recognizer.retry(pair.query, o, {0.0, true}).scale, 0.0);
  EXPECT_THROW(recognizer.retry(pair.query, o, {0.5, false, true}), std::invalid_argument);
  small.retry.scale = 0;
  small.retry.equalised_scales.clear();
  EXPECT_EQ(small.retry.steps().size(), 1u);
  small.retry.fisher = false;
  EXPECT_TRUE(small.retry.steps().empty());
  // A frame of an object not in the index: no match in any try, so the answer is the first
  // try's shortlist (with every try's times added up).
  const cv::Mat other = photo(700, 700).query;
  const RecognizeOptions once = o.withoutRetries();
  EXPECT_TRUE(once.retry.steps().empty());
  const Recognition a = recognizer.recognize(other, once), b = recognizer.recognize(other, o);
  EXPECT_FALSE(a.match);
  EXPECT_FALSE(b.match);
  EXPECT_EQ(b.scale, 1.0);
  ASSERT_EQ(a.candidates.size(), b.candidates.size());
  for (size_t i = 0; i < a.candidates.size(); ++i) EXPECT_EQ(a.candidates[i].id, b.candidates[i].id);
  ASSERT_EQ(a.times.size(), b.times.size());
  o.retry.scale = 1.0;
  EXPECT_THROW(recognizer.recognize(pair.query, o), std::invalid_argument);
  o.retry.scale = 0.75;
  o.retry.equalised_scales = {1.5};
  EXPECT_THROW(recognizer.recognize(pair.query, o), std::invalid_argument);
}

// VerifyOptions::min_vote_score: candidates whose signature-checked votes score below it are
// not matched (frames without a match skip most of their matching); descriptor-checked votes
// are not held to it.
TEST_F(RecognizerTest, CandidatesBelowTheVoteFloorAreNotMatched) {
  Recognizer recognizer(*index, nullptr);
  const synth::WarpedPair pair = photo(kFirstSeed, 91);
  RecognizeOptions o = RecognizeOptions{}.withoutRetries();
  const Recognition found = recognizer.recognize(pair.query, o);
  ASSERT_TRUE(found.match);
  EXPECT_EQ(found.match->id, "cover0");
  EXPECT_GE(found.candidates.at(0).score, o.verify.min_vote_score);
  o.verify.min_vote_score = 1e9f;
  const Recognition none = recognizer.recognize(pair.query, o);
  EXPECT_FALSE(none.match);
  ASSERT_FALSE(none.candidates.empty());
  for (const Recognition::Candidate& c : none.candidates) EXPECT_EQ(c.matches, 0) << c.id;
  o.shortlist.votes.signatures = false;  // descriptor-checked scores: not held to the floor
  const Recognition by_descriptors = recognizer.recognize(pair.query, o);
  ASSERT_TRUE(by_descriptors.match);
  EXPECT_EQ(by_descriptors.match->id, "cover0");
  o.verify.min_vote_score = -1;
  EXPECT_THROW(recognizer.recognize(pair.query, o), std::invalid_argument);
}

// RecognizeOptions::fisher_retry: where voting shortlists nothing (here: no vote passes a
// descriptor check of L2 distance 1), the paper's shortlist of the same features answers.
TEST_F(RecognizerTest, TheFisherRetryAnswersWhereVotingShortlistsNothing) {
  Recognizer recognizer(*index, nullptr);
  RecognizeOptions o;
  o.shortlist.votes.signatures = false;
  o.shortlist.votes.max_distance = 1;
  o.retry.scale = 0;
  o.retry.equalised_scales.clear();
  RecognizeOptions off = o;
  off.retry.fisher = false;
  int found = 0;
  for (int i = 0; i < 3; ++i) {
    const synth::WarpedPair pair = photo(kFirstSeed + uint64_t(i), 77 + uint64_t(i));
    const Recognition without = recognizer.recognize(pair.query, off);
    EXPECT_FALSE(without.match) << i;
    EXPECT_TRUE(without.candidates.empty()) << i;
    const Recognition with = recognizer.recognize(pair.query, o);
    if (!with.match) continue;
    ++found;
    EXPECT_EQ(with.match->id, "cover" + std::to_string(i));
    EXPECT_EQ(with.mode, RecognitionMode::Paper);
    EXPECT_TRUE(with.fisher);
    EXPECT_EQ(with.scale, 1.0);
    EXPECT_FALSE(with.equalised);
    EXPECT_EQ(with.features, without.features);
    EXPECT_GE(with.match->inliers, o.verify.min_inliers);
  }
  EXPECT_EQ(found, 3);
  // On the device: the retry reuses the first try's features, so SIFT's device time counts once
  // (within the host's SIFT time, which the retry adds nothing to).
  Recognizer device(*index, &context(), ExtractorPolicy::AllowOther);
  const cv::Mat frame = photo(kFirstSeed, 77).query;
  device.recognize(frame, o);  // the first call also makes the pipelines: host time to spare
  const Recognition r = device.recognize(frame, o);
  ASSERT_TRUE(r.match);
  EXPECT_EQ(r.mode, RecognitionMode::Paper);
  const auto stage = [](const std::vector<StageTime>& times, const std::string& label) {
    for (const StageTime& t : times)
      if (t.label == label) return t.ms;
    return -1.0;
  };
  EXPECT_GT(stage(r.device_times, "sift"), 0.0);
  EXPECT_LE(stage(r.device_times, "sift"), stage(r.times, "sift") + 0.5);
}

// RecognizeOptions::min_cells: a frame of another cover that shares one corner of an indexed
// one (as covers share a title font, a logo, a photo) gives that reference a few dozen
// inliers, all in that corner. Without the spread test that is an answer, a wrong one.
TEST_F(RecognizerTest, InliersInOneCornerOfTheReferenceAreNoAnswer) {
  Recognizer recognizer(*index, nullptr);
  RecognizeOptions o = RecognizeOptions{}.withoutRetries();
  ASSERT_GT(o.verify.min_cells, 1);  // on by default
  o.shortlist.k = kCovers;
  RecognizeOptions unchecked = o;
  unchecked.verify.min_cells = 0;
  int wrong_without = 0;
  for (int i = 0; i < 3; ++i) {
    cv::Mat other = synth::makeTexturedImage(cover(800 + uint64_t(i)));  // not indexed
    const cv::Mat shared = synth::makeTexturedImage(cover(kFirstSeed + uint64_t(i)));
    const cv::Rect corner(0, 0, 120, 160);  // within 4 of the 16 cells
    shared(corner).copyTo(other(corner));
    synth::WarpOptions warp;
    warp.min_scale = 1.0;
    warp.max_scale = 1.2;
    warp.seed = 60 + uint64_t(i);
    const cv::Matx33d H = synth::randomHomography(other.size(), other.size(), warp);
    const cv::Mat frame = synth::warpImage(other, H, other.size());
    const Recognition without = recognizer.recognize(frame, unchecked);
    const Recognition with = recognizer.recognize(frame, o);
    EXPECT_FALSE(with.match) << i << ": " << with.match->id << " with " << with.match->inliers;
    if (without.match) {
      EXPECT_EQ(without.match->id, "cover" + std::to_string(i));  // the shared corner
      EXPECT_LT(without.match->inliers, o.verify.enough_inliers) << "not a borderline candidate";
      ++wrong_without;
      std::printf("cover %d's corner: %d inliers, no answer with the spread test\n", i,
                  without.match->inliers);
    }
  }
  EXPECT_GE(wrong_without, 2) << "the shared corners are not answered without the test: no test of it";
}

// Guided matching (RecognizeOptions::guided_min_inliers) on a reference whose halves are the
// same picture: most of a view's features then have a second neighbour as near as the first
// (their copy in the other half) and fail the ratio test, leaving the few near the seam and
// the edges. Near the homography's projections the copies no longer compete.
TEST(GuidedMatching, RecognisesAReferenceWhoseHalvesRepeat) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("jaguar_guided_" + std::to_string(::getpid()));
  const cv::Mat half = synth::makeTexturedImage(test::coverTexture(4242, 150, 400, 80));
  cv::Mat twins;
  cv::hconcat(half, half, twins);
  const IndexFile index = test::writeIndexOf(
      dir, {twins, synth::makeTexturedImage(cover(4243)), synth::makeTexturedImage(cover(4244))});
  Recognizer recognizer(index, nullptr);
  // The ratio test leaves these views 50-65 inliers: an answer here needs 100.
  RecognizeOptions guided = RecognizeOptions{}.withoutRetries();
  ASSERT_GT(guided.verify.guided_min_inliers, 0);  // on by default
  guided.verify.min_inliers = 100;
  // The votes pair the copies by their signatures, not by a ratio test: the 2-NN path alone here.
  guided.verify.vote_matches = false;
  RecognizeOptions plain = guided;
  plain.verify.guided_min_inliers = 0;
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    synth::WarpOptions warp;
    warp.max_rotation_deg = 30;
    warp.min_scale = 0.9;
    warp.max_scale = 1.2;
    warp.max_perspective = 0.2;
    warp.seed = seed;
    const cv::Size size(420, 520);
    const cv::Matx33d H = synth::randomHomography(twins.size(), size, warp);
    synth::Degradation noise;
    noise.noise_sigma = 2;
    noise.seed = seed;
    const cv::Mat view = synth::degrade(synth::warpImage(twins, H, size), noise);
    const Recognition without = recognizer.recognize(view, plain);
    const Recognition with = recognizer.recognize(view, guided);
    ASSERT_TRUE(with.match) << "view " << seed;
    EXPECT_EQ(with.match->id, "cover0");
    expectCornersNear(*with.match, H, "view " + std::to_string(seed));
    EXPECT_FALSE(without.match) << "view " << seed << ": the ratio test alone answers it";
    EXPECT_TRUE(with.candidates[0].guided);
    std::printf("view %d: %d ratio-test matches, no answer without guided matching; %d inliers with it\n",
                int(seed), without.candidates.empty() ? 0 : without.candidates[0].matches,
                with.match->inliers);
  }
  std::filesystem::remove_all(dir);
}

TEST_F(RecognizerTest, EncodedBytesAndBadBytes) {
  Recognizer recognizer(*index, nullptr);
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", photo(kFirstSeed + 3, 77).query, jpeg, {cv::IMWRITE_JPEG_QUALITY, 85});
  const Recognition r = recognizer.recognize(std::span<const uint8_t>(jpeg));
  ASSERT_TRUE(r.match);
  EXPECT_EQ(r.match->id, "cover3");
  EXPECT_GE(r.times.front().ms, 0.0);
  EXPECT_THROW(recognizer.recognize(std::span<const uint8_t>()), std::invalid_argument);
  const std::vector<uint8_t> garbage(1000, 0x5A);
  EXPECT_THROW(recognizer.recognize(std::span<const uint8_t>(garbage)), std::invalid_argument);
  const std::vector<uint8_t> truncated(jpeg.begin(), jpeg.begin() + 200);
  EXPECT_THROW(recognizer.recognize(std::span<const uint8_t>(truncated)), std::invalid_argument);
  RecognizeOptions bad;
  bad.shortlist.k = 0;
  EXPECT_THROW(recognizer.recognize(photo(kFirstSeed, 1).query, bad), std::invalid_argument);
}

TEST_F(RecognizerTest, SwitchesToAnUpdatedIndexButNotToAnotherModel) {
  Recognizer recognizer(*index, nullptr);
  IndexContents fewer = index->load();
  removeReferences(fewer, {"cover2"});
  const std::string path = (dir / "fewer.jgi").string();
  writeIndex(path, fewer);
  const IndexFile updated = IndexFile::open(path);
  recognizer.setDatabase(updated);
  EXPECT_EQ(&recognizer.database(), &updated);
  RecognizeOptions all;
  all.shortlist.k = kCovers - 1;
  EXPECT_FALSE(recognizer.recognize(photo(kFirstSeed + 2, 3).query, all).match);
  const Recognition r = recognizer.recognize(photo(kFirstSeed + 4, 3).query);
  ASSERT_TRUE(r.match);
  EXPECT_EQ(r.match->id, "cover4");
  EXPECT_EQ(r.match->row, size_t(updated.find("cover4")));

  const IndexFile other = test::writeGeneratedIndex(dir / "other", 3, 900, cover);  // its own model
  EXPECT_THROW(recognizer.setDatabase(other), std::invalid_argument);
  EXPECT_EQ(&recognizer.database(), &updated);
}

}  // namespace
}  // namespace jaguar
