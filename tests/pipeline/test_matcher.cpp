#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "pipeline/features.hpp"
#include "pipeline/matcher.hpp"
#include "tests/support/descriptors.hpp"
#include "tests/support/vulkan_test.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

class VulkanMatcherTest : public test::VulkanTest {};

using test::randomDescriptors;

// Queries of which every other one is a train row plus noise of +-10, so that about half pass
// the ratio test and the matches compared are not just the empty set.
cv::Mat plantedQueries(int rows, const cv::Mat& train, uint64_t seed) {
  cv::Mat q = randomDescriptors(rows, seed);
  if (train.rows == 0) return q;
  const auto pick = test::randomUints(size_t(rows), seed + 1, uint32_t(train.rows - 1));
  const auto noise = test::randomUints(size_t(rows) * kDescriptorLength, seed + 2, 20);
  for (int r = 0; r < rows; r += 2)
    for (int c = 0; c < kDescriptorLength; ++c) {
      const float v =
          train.at<float>(int(pick[r]), c) + float(noise[size_t(r) * kDescriptorLength + c]) - 10.0f;
      q.at<float>(r, c) = std::clamp(v, 0.0f, 255.0f);
    }
  return q;
}

// Naive reference: squared distances in double, nearest first, ties to the lower index.
std::vector<NearestTwo> bruteForce(const cv::Mat& query, const cv::Mat& train) {
  std::vector<NearestTwo> out(query.rows);
  for (int i = 0; i < query.rows; ++i) {
    double b1 = INFINITY, b2 = INFINITY;
    for (int j = 0; j < train.rows; ++j) {
      double d = 0;
      for (int c = 0; c < kDescriptorLength; ++c) {
        const double e = double(query.at<float>(i, c)) - train.at<float>(j, c);
        d += e * e;
      }
      if (d < b1) {
        b2 = b1;
        out[i].second = out[i].best;
        b1 = d;
        out[i].best = j;
      } else if (d < b2) {
        b2 = d;
        out[i].second = j;
      }
    }
    out[i].best_distance = float(std::sqrt(b1));
    out[i].second_distance = float(std::sqrt(b2));
  }
  return out;
}

// Same neighbours; distances equal (`exact`, for integer-valued inputs) or within 1e-3 relative.
void expectSameNearest(const std::vector<NearestTwo>& got, const std::vector<NearestTwo>& want, bool exact) {
  ASSERT_EQ(got.size(), want.size());
  size_t bad = 0;
  for (size_t i = 0; i < want.size() && bad < 5; ++i) {
    const NearestTwo &g = got[i], &w = want[i];
    const auto close = [&](float a, float b) {
      if (std::isinf(b)) return std::isinf(a);
      return exact ? a == b : std::abs(a - b) <= 1e-3f * std::max(1.0f, b);
    };
    if (g.best != w.best || g.second != w.second || !close(g.best_distance, w.best_distance) ||
        !close(g.second_distance, w.second_distance)) {
      ADD_FAILURE() << "query " << i << ": got (" << g.best << ", " << g.best_distance << "), (" << g.second
                    << ", " << g.second_distance << "); want (" << w.best << ", " << w.best_distance << "), ("
                    << w.second << ", " << w.second_distance << ")";
      ++bad;
    }
  }
}

void expectSameMatches(const std::vector<cv::DMatch>& got, const std::vector<cv::DMatch>& want, bool exact) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    ASSERT_EQ(got[i].queryIdx, want[i].queryIdx) << "match " << i;
    ASSERT_EQ(got[i].trainIdx, want[i].trainIdx) << "match " << i;
    if (exact)
      ASSERT_EQ(got[i].distance, want[i].distance) << "match " << i;
    else
      ASSERT_NEAR(got[i].distance, want[i].distance, 1e-3f * std::max(1.0f, want[i].distance))
          << "match " << i;
  }
}

// --- options and the shared ratio test ---------------------------------------------------

TEST(MatchOptions, RatioMustLieInZeroToOne) {
  EXPECT_NO_THROW(MatchOptions{}.check());
  EXPECT_FLOAT_EQ(MatchOptions{}.ratio, 0.8f);
  EXPECT_NO_THROW(MatchOptions{1.0f}.check());
  for (float bad : {0.0f, -0.5f, 1.01f, std::numeric_limits<float>::quiet_NaN()})
    EXPECT_THROW(MatchOptions{bad}.check(), std::invalid_argument) << bad;
  CpuMatcher cpu;
  EXPECT_THROW(cpu.match(randomDescriptors(2, 1), randomDescriptors(2, 2), MatchOptions{2.0f}),
               std::invalid_argument);
}

TEST(MatchRatioTest, KeepsDistinctiveNearestOnly) {
  std::vector<NearestTwo> n(6);
  n[0] = {3, 4, 1.0f, 2.0f};                  // 1 < 0.8 * 2: kept
  n[1] = {5, 6, 1.7f, 2.0f};                  // 1.7 > 1.6: dropped
  n[2] = {7, 8, 2.0f, 2.0f};                  // a tie is never distinctive
  n[3] = {9, NearestTwo::kNone, 5.0f, kInf};  // one train row: no second, kept
  n[4] = {};                                  // empty train set: nothing
  n[5] = {1, 2, 0.0f, 0.0f};                  // duplicates at distance 0: dropped
  const auto m = ratioTest(n, {});
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[0].queryIdx, 0);
  EXPECT_EQ(m[0].trainIdx, 3);
  EXPECT_EQ(m[0].distance, 1.0f);
  EXPECT_EQ(m[1].queryIdx, 3);
  EXPECT_EQ(m[1].trainIdx, 9);
  EXPECT_EQ(ratioTest(n, MatchOptions{0.9f}).size(), 3u);  // 1.7 < 1.8
}

TEST(MatchDescriptors, AcceptsFloatBytesAndEmptyRejectsTheRest) {
  EXPECT_EQ(descriptorsAsFloat(cv::Mat(), "x").rows, 0);
  EXPECT_EQ(descriptorsAsFloat(cv::Mat(0, 128, CV_32F), "x").rows, 0);
  const cv::Mat bytes(3, 128, CV_8U, cv::Scalar(7));
  const cv::Mat f = descriptorsAsFloat(bytes, "x");
  EXPECT_EQ(f.type(), CV_32FC1);
  EXPECT_EQ(f.at<float>(2, 127), 7.0f);
  for (const cv::Mat& bad : {cv::Mat(2, 64, CV_32F, cv::Scalar(0)), cv::Mat(2, 129, CV_32F, cv::Scalar(0)),
                             cv::Mat(2, 128, CV_64F, cv::Scalar(0)), cv::Mat(2, 128, CV_32FC2, cv::Scalar(0)),
                             cv::Mat(2, 128, CV_16U, cv::Scalar(0))})
    EXPECT_THROW(descriptorsAsFloat(bad, "query"), std::invalid_argument);
  cv::Mat nan(2, 128, CV_32F, cv::Scalar(1));
  nan.at<float>(1, 5) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(descriptorsAsFloat(nan, "train"), std::invalid_argument);
  try {
    descriptorsAsFloat(cv::Mat(2, 64, CV_32F, cv::Scalar(0)), "query");
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("128 columns"), std::string::npos) << e.what();
  }
}

// --- the CPU matcher is OpenCV's, and OpenCV does what we document ----------------------

TEST(CpuMatcher, AgreesWithNaiveBruteForceIncludingTies) {
  cv::Mat train = randomDescriptors(53, 11);
  train.row(7).copyTo(train.row(30));  // duplicates: equal distances to every query
  train.row(7).copyTo(train.row(41));
  cv::Mat query = plantedQueries(37, train, 12);
  train.row(7).copyTo(query.row(1));  // nearest and second at distance 0 (rows 7 and 30)
  CpuMatcher cpu;
  const auto got = cpu.nearestTwo(query, train);
  expectSameNearest(got, bruteForce(query, train), true);
  EXPECT_EQ(got[1].best, 7);
  EXPECT_EQ(got[1].second, 30);
  EXPECT_EQ(got[1].best_distance, 0.0f);
  ASSERT_EQ(cpu.lastTimes().size(), 1u);
}

TEST(CpuMatcher, EmptyAndSingleRowSets) {
  CpuMatcher cpu;
  const cv::Mat train = randomDescriptors(1, 3), query = randomDescriptors(4, 4);
  EXPECT_TRUE(cpu.match(cv::Mat(), train).empty());
  EXPECT_TRUE(cpu.nearestTwo(cv::Mat(0, 128, CV_32F), train).empty());
  const auto none = cpu.nearestTwo(query, cv::Mat());
  ASSERT_EQ(none.size(), 4u);
  for (const auto& n : none) EXPECT_EQ(n, NearestTwo{});
  EXPECT_TRUE(cpu.match(query, cv::Mat()).empty());
  const auto one = cpu.nearestTwo(query, train);
  for (const auto& n : one) {
    EXPECT_EQ(n.best, 0);
    EXPECT_EQ(n.second, NearestTwo::kNone);
    EXPECT_EQ(n.second_distance, kInf);
  }
  EXPECT_EQ(cpu.match(query, train).size(), 4u);  // documented: no second neighbour keeps the match
}

// --- Vulkan against CPU ----------------------------------------------------------------------

TEST_F(VulkanMatcherTest, MatchesCpuOnRandomSizes) {
  VulkanMatcher gpu(context());
  CpuMatcher cpu;
  uint64_t seed = 100;
  // Odd sizes and sizes around the work shape (8 x 8 queries per workgroup on lavapipe),
  // growing and shrinking so that buffers are reused and grown.
  for (auto [nq, nt] : {std::pair{1, 1},
                        {1, 2},
                        {2, 1},
                        {5, 1000},
                        {1000, 7},
                        {63, 65},
                        {64, 64},
                        {65, 63},
                        {1000, 1000},
                        {3, 3},
                        {129, 257},
                        {513, 31},
                        {1, 300},
                        {300, 1}}) {
    SCOPED_TRACE(testing::Message() << nq << " queries x " << nt << " train");
    const cv::Mat train = randomDescriptors(nt, seed++);
    const cv::Mat query = plantedQueries(nq, train, seed++);
    expectSameNearest(gpu.nearestTwo(query, train), cpu.nearestTwo(query, train), true);
    ASSERT_FALSE(gpu.lastTimes().empty());
    const auto want = cpu.match(query, train);
    expectSameMatches(gpu.match(query, train), want, true);
    if (nq >= 100 && nt >= 100) {
      EXPECT_GT(want.size(), size_t(nq) / 4) << "the planted matches should pass";
    }
  }
}

// Every code path on any device: the float kernel with and without shared-memory tiles,
// several queries per invocation, train sets cut into pieces and merged, and bindings small
// enough that the train rows need several windows and the queries several chunks.
TEST_F(VulkanMatcherTest, EveryWorkShapeGivesTheSameResults) {
  CpuMatcher cpu;
  std::vector<std::pair<std::string, MatcherShape>> shapes;
  shapes.push_back({"device default", MatcherShape::forDevice(context().device())});
  MatcherShape s;
  s.byte_kernel = false;
  s.tile_rows = 16;
  shapes.push_back({"float, tiles of 16", s});
  s.tile_rows = 0;
  s.queries_per_invocation = 3;
  s.workgroup = 32;
  shapes.push_back({"float, no tiles, 3 per invocation", s});
  s = MatcherShape{};
  s.byte_kernel = true;
  s.queries_per_invocation = 5;
  s.workgroup = 16;
  s.target_workgroups = 64;
  s.min_piece_rows = 7;
  shapes.push_back({"bytes, many pieces", s});
  s = MatcherShape{};
  s.tile_rows = 5;
  s.target_workgroups = 16;
  s.min_piece_rows = 10;
  s.max_binding_bytes = 16 * 512;  // 16 float rows per window and per query chunk
  shapes.push_back({"float, tiles of 5, 8 KiB bindings", s});
  s.byte_kernel = true;
  s.queries_per_invocation = 2;
  s.max_binding_bytes = 16 * 512;  // 64 byte rows per window
  shapes.push_back({"bytes, 8 KiB bindings", s});

  uint64_t seed = 300;
  for (const auto& [label, shape] : shapes) {
    VulkanMatcher gpu(context(), shape);
    for (auto [nq, nt] : {std::pair{1, 1}, {37, 1}, {50, 211}, {200, 333}}) {
      SCOPED_TRACE(testing::Message() << label << ": " << nq << " x " << nt);
      const cv::Mat train = randomDescriptors(nt, seed++);
      const cv::Mat query = plantedQueries(nq, train, seed++);
      expectSameNearest(gpu.nearestTwo(query, train), cpu.nearestTwo(query, train), true);
    }
  }
}

TEST_F(VulkanMatcherTest, ByteInputAndNonContiguousInputAsFloat) {
  VulkanMatcher gpu(context());
  CpuMatcher cpu;
  const cv::Mat train = randomDescriptors(150, 21), query = plantedQueries(90, train, 22);
  cv::Mat train8, query8;
  train.convertTo(train8, CV_8U);
  query.convertTo(query8, CV_8U);
  const auto want = cpu.match(query, train);
  expectSameMatches(gpu.match(query8, train8), want, true);
  expectSameMatches(gpu.match(query8, train), want, true);  // mixed types
  expectSameMatches(cpu.match(query8, train8), want, true);
  // A column range of a wider matrix: rows are not contiguous.
  cv::Mat wide(90, 256, CV_32F, cv::Scalar(0));
  query.copyTo(wide.colRange(64, 192));
  expectSameMatches(gpu.match(wide.colRange(64, 192), train), want, true);
}

TEST_F(VulkanMatcherTest, NonIntegerDescriptorsUseTheFloatKernel) {
  VulkanMatcher gpu(context());
  CpuMatcher cpu;
  const auto tv = test::randomFloats(size_t(211) * 128, 31, 0.0f, 1.0f);
  const auto qv = test::randomFloats(size_t(77) * 128, 32, 0.0f, 1.0f);
  const cv::Mat train = cv::Mat(211, 128, CV_32F, const_cast<float*>(tv.data())).clone();
  cv::Mat query = cv::Mat(77, 128, CV_32F, const_cast<float*>(qv.data())).clone();
  for (int r = 0; r < query.rows; r += 3) query.row(r) = train.row(r) * 0.9 + query.row(r) * 0.1;
  expectSameNearest(gpu.nearestTwo(query, train), cpu.nearestTwo(query, train), false);
  expectSameMatches(gpu.match(query, train), cpu.match(query, train), false);
  bool bytes = false;
  for (const auto& t : gpu.lastTimes()) bytes |= t.label.find("bytes") != std::string::npos;
  EXPECT_FALSE(bytes) << "fractional values must not go through the byte kernel";
}

TEST_F(VulkanMatcherTest, EmptyInputsAndWrongShapes) {
  VulkanMatcher gpu(context());
  const cv::Mat train = randomDescriptors(10, 41), query = randomDescriptors(4, 42);
  EXPECT_TRUE(gpu.match(cv::Mat(), train).empty());
  EXPECT_TRUE(gpu.nearestTwo(cv::Mat(0, 128, CV_32F), train).empty());
  const auto none = gpu.nearestTwo(query, cv::Mat(0, 128, CV_8U));
  ASSERT_EQ(none.size(), 4u);
  for (const auto& n : none) EXPECT_EQ(n, NearestTwo{});
  EXPECT_TRUE(gpu.match(query, cv::Mat()).empty());
  EXPECT_THROW(gpu.match(cv::Mat(4, 127, CV_32F, cv::Scalar(0)), train), std::invalid_argument);
  EXPECT_THROW(gpu.match(query, cv::Mat(4, 128, CV_64F, cv::Scalar(0))), std::invalid_argument);
  EXPECT_THROW(gpu.match(query, cv::Mat(4, 128, CV_8UC3, cv::Scalar(0))), std::invalid_argument);
  // Still usable after refusing.
  CpuMatcher cpu;
  expectSameNearest(gpu.nearestTwo(query, train), cpu.nearestTwo(query, train), true);
}

TEST_F(VulkanMatcherTest, SingleTrainRowKeepsTheMatchOnBoth) {
  VulkanMatcher gpu(context());
  CpuMatcher cpu;
  const cv::Mat train = randomDescriptors(1, 51), query = randomDescriptors(70, 52);
  const auto got = gpu.nearestTwo(query, train);
  expectSameNearest(got, cpu.nearestTwo(query, train), true);
  for (const auto& n : got) {
    EXPECT_EQ(n.second, NearestTwo::kNone);
    EXPECT_EQ(n.second_distance, kInf);
  }
  const auto m = gpu.match(query, train);
  EXPECT_EQ(m.size(), 70u);
  expectSameMatches(m, cpu.match(query, train), true);
}

// Duplicate train rows give equal distances: the lower index is the nearest, the next copy
// the second, and the ratio test drops the match; the same on both implementations, also
// when the copies fall into different pieces and windows of a split train set.
TEST_F(VulkanMatcherTest, TiesGoToTheLowerTrainIndex) {
  CpuMatcher cpu;
  MatcherShape split = MatcherShape::forDevice(context().device());
  split.target_workgroups = 1000;
  split.min_piece_rows = 16;
  split.max_binding_bytes = 16 * 512;
  for (const MatcherShape& shape : {MatcherShape::forDevice(context().device()), split}) {
    VulkanMatcher gpu(context(), shape);
    cv::Mat train = randomDescriptors(400, 61);
    for (int copy : {150, 399}) train.row(20).copyTo(train.row(copy));   // three copies of row 20
    for (int copy : {100, 333}) train.row(250).copyTo(train.row(copy));  // row 100 comes first
    cv::Mat query = randomDescriptors(6, 62);
    train.row(20).copyTo(query.row(0));  // exact: 20 and 150 at distance 0
    train.row(20).copyTo(query.row(1));  // near: 20 and 150 at equal distance 1
    query.at<float>(1, 9) += query.at<float>(1, 9) < 255 ? 1.0f : -1.0f;
    train.row(250).copyTo(query.row(2));  // 100 and 250
    const auto got = gpu.nearestTwo(query, train);
    expectSameNearest(got, cpu.nearestTwo(query, train), true);
    EXPECT_EQ(got[0].best, 20);
    EXPECT_EQ(got[0].second, 150);
    EXPECT_EQ(got[1].best, 20);
    EXPECT_EQ(got[1].second, 150);
    EXPECT_EQ(got[1].best_distance, got[1].second_distance);
    EXPECT_EQ(got[2].best, 100);
    EXPECT_EQ(got[2].second, 250);
    const auto m = gpu.match(query, train);
    for (const auto& x : m) EXPECT_GT(x.queryIdx, 2) << "a tie must not pass the ratio test";
    expectSameMatches(m, cpu.match(query, train), true);
  }
}

TEST_F(VulkanMatcherTest, BatchEqualsOneCallPerSet) {
  CpuMatcher cpu;
  MatcherShape split = MatcherShape::forDevice(context().device());
  split.target_workgroups = 200;
  split.min_piece_rows = 20;
  for (const MatcherShape& shape : {MatcherShape::forDevice(context().device()), split}) {
    VulkanMatcher gpu(context(), shape);
    const std::vector<cv::Mat> sets = {randomDescriptors(300, 71), cv::Mat(), randomDescriptors(1, 72),
                                       randomDescriptors(77, 73), randomDescriptors(129, 74)};
    const cv::Mat query = plantedQueries(150, sets[0], 75);
    const auto got = gpu.nearestTwoBatch(query, sets);
    ASSERT_EQ(got.size(), sets.size());
    for (size_t s = 0; s < sets.size(); ++s) {
      SCOPED_TRACE(testing::Message() << "set " << s);
      expectSameNearest(got[s], cpu.nearestTwo(query, sets[s]), true);
    }
    const auto matches = gpu.matchBatch(query, sets);
    const auto want = cpu.matchBatch(query, sets);
    ASSERT_EQ(matches.size(), want.size());
    for (size_t s = 0; s < sets.size(); ++s) expectSameMatches(matches[s], want[s], true);
    EXPECT_TRUE(gpu.nearestTwoBatch(query, {}).empty());
  }
}

// Real SIFT descriptors of a synthetic cover and a warped, degraded photo of it: the same
// matches on both, and most of them where the known homography puts them.
TEST_F(VulkanMatcherTest, SiftOnAWarpedPairMatchesWhereTheHomographySays) {
  synth::TextureOptions texture;
  texture.seed = 5;
  synth::WarpOptions warp;
  warp.seed = 5;
  warp.min_scale = 0.8;
  warp.max_scale = 1.25;
  warp.max_rotation_deg = 40;
  synth::Degradation degradation;
  degradation.blur_sigma = 0.6;
  degradation.noise_sigma = 2.0;
  degradation.seed = 5;
  const synth::WarpedPair pair = synth::makeWarpedPair(texture, warp, degradation);
  OpenCvSift sift;
  const Features ref = sift.extract(pair.reference), view = sift.extract(pair.query);
  ASSERT_GT(ref.size(), 100u);
  ASSERT_GT(view.size(), 100u);
  cv::Mat rounded;
  view.descriptors.convertTo(rounded, CV_32S);
  rounded.convertTo(rounded, CV_32F);
  ASSERT_EQ(cv::norm(rounded, view.descriptors, cv::NORM_INF), 0.0) << "SIFT descriptors are integer-valued";

  VulkanMatcher gpu(context());
  CpuMatcher cpu;
  const auto want = cpu.match(view.descriptors, ref.descriptors);
  const auto got = gpu.match(view.descriptors, ref.descriptors);
  expectSameMatches(got, want, true);
  size_t correct = 0;
  for (const cv::DMatch& m : got) {
    const Keypoint &q = view.keypoints[m.queryIdx], &r = ref.keypoints[m.trainIdx];
    const cv::Point2d mapped = synth::applyHomography(pair.H, {r.x, r.y});
    correct += std::hypot(mapped.x - q.x, mapped.y - q.y) < 3.0;
  }
  EXPECT_GT(got.size(), 50u);
  EXPECT_GT(correct, got.size() * 8 / 10) << correct << " of " << got.size() << " matches within 3 px";
}

}  // namespace
}  // namespace jaguar
