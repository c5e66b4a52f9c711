#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <random>

#include "pipeline/homography_ransac.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class VulkanHomographyRansacTest : public test::VulkanTest {};

// `inliers` pairs that a perspective homography maps exactly (plus up to `noise` px), then
// `outliers` pairs of random points, shuffled.
std::vector<PointPair> plantedSet(int inliers, int outliers, float noise, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> coord(0.0f, 500.0f), jitter(-noise, noise), tilt(-4e-4f, 4e-4f),
      shift(-60.0f, 60.0f), turn(-0.6f, 0.6f), zoom(0.5f, 1.6f);
  const float a = turn(rng), z = zoom(rng);
  const cv::Matx33f H(z * std::cos(a), -z * std::sin(a), shift(rng), z * std::sin(a), z * std::cos(a),
                      shift(rng), tilt(rng), tilt(rng), 1.0f);
  std::vector<PointPair> set;
  for (int i = 0; i < inliers; ++i) {
    const float x = coord(rng), y = coord(rng);
    const cv::Vec3f p = H * cv::Vec3f(x, y, 1.0f);
    set.push_back({x, y, p[0] / p[2] + jitter(rng), p[1] / p[2] + jitter(rng)});
  }
  for (int i = 0; i < outliers; ++i) set.push_back({coord(rng), coord(rng), coord(rng), coord(rng)});
  std::shuffle(set.begin(), set.end(), rng);
  return set;
}

TEST(HomographyRansac, FindsThePlantedHomographyAmongOutliers) {
  PointPairSets sets;
  sets.add(plantedSet(40, 60, 1.0f, 1));  // 40% inliers
  sets.add(plantedSet(0, 50, 0.0f, 2));   // clutter alone
  sets.add(plantedSet(12, 0, 0.5f, 3));   // all inliers, few
  const std::vector<int> best = CpuHomographyRansac().bestInliers(sets, {});
  ASSERT_EQ(best.size(), 3u);
  EXPECT_GE(best[0], 38);  // a 200-sample draw misses an all-inlier sample at 40% once in ~10^5
  EXPECT_LE(best[0], 46);  // plus a few chance outliers within 6 px
  EXPECT_LE(best[1], 8);
  EXPECT_EQ(best[2], 12);
}

TEST(HomographyRansac, SmallDegenerateAndMirroredSetsScoreNothing) {
  PointPairSets sets;
  sets.add(plantedSet(7, 0, 0.0f, 4));  // below min_pairs (8)
  std::vector<PointPair> line, mirrored;
  for (int i = 0; i < 20; ++i) line.push_back({float(i) * 10, float(i) * 5, float(i) * 7, float(i) * 3});
  for (int i = 0; i < 20; ++i) {
    const float x = float((i * 37) % 200), y = float((i * 91) % 150);
    mirrored.push_back({x, y, 300 - x, y});  // a reflection: no camera sees a plane so
  }
  sets.add(line);
  sets.add(mirrored);
  sets.add({});
  const std::vector<int> best = CpuHomographyRansac().bestInliers(sets, {});
  EXPECT_EQ(best, (std::vector<int>{0, 0, 0, 0}));
}

TEST(HomographyRansac, AgreesWithOpenCvOnTheInliersOfACleanSet) {
  const std::vector<PointPair> set = plantedSet(50, 50, 0.0f, 5);
  PointPairSets sets;
  sets.add(set);
  std::vector<cv::Point2f> from, to;
  for (const PointPair& p : set) {
    from.push_back({p.from_x, p.from_y});
    to.push_back({p.to_x, p.to_y});
  }
  std::vector<uint8_t> mask;
  ASSERT_FALSE(cv::findHomography(from, to, cv::RANSAC, 6.0, mask, 2000).empty());
  EXPECT_EQ(CpuHomographyRansac().bestInliers(sets, {})[0], cv::countNonZero(mask));
}

TEST(HomographyRansac, OptionsAreChecked) {
  PointPairSets sets;
  HomographyRansacOptions o;
  o.hypotheses = 0;
  EXPECT_THROW(CpuHomographyRansac().bestInliers(sets, o), std::invalid_argument);
  o = {};
  o.threshold_px = -1;
  EXPECT_THROW(CpuHomographyRansac().bestInliers(sets, o), std::invalid_argument);
  o = {};
  o.min_pairs = 3;
  EXPECT_THROW(CpuHomographyRansac().bestInliers(sets, o), std::invalid_argument);
}

TEST_F(VulkanHomographyRansacTest, GivesTheCpuCountsForEverySet) {
  PointPairSets sets;
  for (uint32_t s = 0; s < 60; ++s)
    sets.add(plantedSet(int(s % 7) * 9, int(s % 5) * 20 + 3, float(s % 4), 100 + s));
  sets.add({});
  HomographyRansacOptions options;
  VulkanHomographyRansac device(context());
  for (const int hypotheses : {1, 200, 333}) {
    options.hypotheses = hypotheses;
    options.seed = uint32_t(hypotheses) * 7919u;
    const std::vector<int> cpu = CpuHomographyRansac().bestInliers(sets, options);
    const std::vector<int> gpu = device.bestInliers(sets, options);
    EXPECT_EQ(gpu, cpu) << hypotheses << " hypotheses";
  }
  int found = 0;
  for (int v : CpuHomographyRansac().bestInliers(sets, options)) found += v > 0;
  EXPECT_GT(found, 40);  // the comparison is not of zeros
  EXPECT_TRUE(device.bestInliers({}, options).empty());
}

}  // namespace
}  // namespace jaguar
