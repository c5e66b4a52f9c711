#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "recognition/verification.hpp"
#include "tests/support/descriptors.hpp"

namespace jaguar {
namespace {

cv::Point2f project(const cv::Matx33d& H, float x, float y) {
  const double w = H(2, 0) * x + H(2, 1) * y + H(2, 2);
  return {float((H(0, 0) * x + H(0, 1) * y + H(0, 2)) / w), float((H(1, 0) * x + H(1, 1) * y + H(1, 2)) / w)};
}

Keypoint at(cv::Point2f p) {
  Keypoint k;
  k.x = p.x;
  k.y = p.y;
  k.size = 4;
  return k;
}

// Reference keypoints on a grid, a perspective view of them with jittered positions and noisy
// descriptors, and the frame's other keypoints: near copies of some projections with worse
// descriptors, exact descriptor copies away from their projection, unrelated ones.
struct Scene {
  cv::Matx33d H{0.8, 0.1, 40, -0.05, 0.9, 30, 2e-4, 1e-4, 1};
  std::vector<Keypoint> reference, frame;
  cv::Mat reference_descriptors, frame_descriptors;
  std::vector<int> truth;  // frame keypoint i's reference keypoint, -1 for the others

  Scene() {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> jitter(-3.0f, 3.0f);
    std::uniform_int_distribution<int> noise(-5, 5), more_noise(-12, 12);
    for (int y = 0; y < 8; ++y)
      for (int x = 0; x < 6; ++x)
        reference.push_back(at({20.0f + 50.0f * float(x), 20.0f + 50.0f * float(y)}));
    const int n = int(reference.size());
    reference_descriptors = test::randomDescriptors(n, 11);
    const auto add = [&](cv::Point2f p, const cv::Mat& d, int t) {
      frame.push_back(at(p));
      frame_descriptors.push_back(d);
      truth.push_back(t);
    };
    const auto noisy = [&](int j, std::uniform_int_distribution<int>& dist) {
      cv::Mat d = reference_descriptors.row(j).clone();
      for (int c = 0; c < d.cols; ++c)
        d.at<float>(c) = std::clamp(d.at<float>(c) + float(dist(rng)), 0.0f, 255.0f);
      return d;
    };
    for (int j = 0; j < n; ++j) {
      const cv::Point2f p = project(H, reference[size_t(j)].x, reference[size_t(j)].y);
      add(p + cv::Point2f(jitter(rng), jitter(rng)), noisy(j, noise), j);
      if (j % 4 == 0) add(p + cv::Point2f(jitter(rng), jitter(rng)), noisy(j, more_noise), -1);  // worse twin
      if (j % 5 == 0) add(p + cv::Point2f(25, 0), reference_descriptors.row(j).clone(), -1);     // too far
    }
    const cv::Mat unrelated = test::randomDescriptors(20, 12);
    for (int i = 0; i < unrelated.rows; ++i)
      add(project(H, 20.0f + 12.0f * float(i), 45.0f + 15.0f * float(i)), unrelated.row(i), -1);
  }
};

// The homography taking a 300 x 400 reference's corners to `to` (TL, TR, BR, BL).
cv::Matx33d cornersTo(std::array<cv::Point2f, 4> to) {
  const cv::Point2f from[4] = {{-0.5f, -0.5f}, {299.5f, -0.5f}, {299.5f, 399.5f}, {-0.5f, 399.5f}};
  return cv::Matx33d(cv::getPerspectiveTransform(from, to.data()));
}

TEST(PlausibleView, ConvexUnmirroredViewsInFrontOfTheCamera) {
  EXPECT_TRUE(plausibleView(cv::Matx33d::eye(), 300, 400));
  // A steep perspective view (one side a third of the other), rotated, partly outside the frame.
  EXPECT_TRUE(plausibleView(cornersTo({{{-50, 20}, {200, 100}, {210, 260}, {-60, 420}}}), 300, 400));
  EXPECT_TRUE(plausibleView(cv::Matx33d(0, -1, 400, 1, 0, 0, 0, 0, 1), 300, 400));  // 90 degrees
  // Mirrored: the corners turn the other way.
  EXPECT_FALSE(plausibleView(cv::Matx33d(-1, 0, 299, 0, 1, 0, 0, 0, 1), 300, 400));
  EXPECT_FALSE(plausibleView(cornersTo({{{200, 100}, {-50, 20}, {-60, 420}, {210, 260}}}), 300, 400));
  // Folded over itself (two corners swapped: a bow tie), or not convex (a corner pushed inside).
  EXPECT_FALSE(plausibleView(cornersTo({{{0, 0}, {300, 400}, {300, 0}, {0, 400}}}), 300, 400));
  EXPECT_FALSE(plausibleView(cornersTo({{{0, 0}, {300, 0}, {100, 100}, {0, 400}}}), 300, 400));
  // The horizon through the reference: part of it behind the camera.
  EXPECT_FALSE(plausibleView(cv::Matx33d(1, 0, 0, 0, 1, 0, -0.005, 0, 1), 300, 400));
  // Degenerate.
  EXPECT_FALSE(plausibleView(cv::Matx33d::zeros(), 300, 400));
  EXPECT_FALSE(plausibleView(cv::Matx33d(1, 0, 0, 0, 0, 0, 0, 0, 1), 300, 400));  // onto a line
  EXPECT_FALSE(plausibleView(cv::Matx33d(std::nan(""), 0, 0, 0, 1, 0, 0, 0, 1), 300, 400));
}

TEST(InlierCells, CountsTheCellsOfAFourByFourGridThatInliersReach) {
  // A 400 x 300 reference: cells 100 x 75 px. Keypoints in cells (0, 0), (0, 0), (3, 3), (1, 2)
  // and, on the far corner's edge, (3, 3) again.
  std::vector<Keypoint> ref = {at({10, 10}), at({90, 60}), at({399.4f, 299.4f}), at({150, 160}),
                               at({-0.5f, 299})};
  std::vector<cv::DMatch> m;
  for (int j = 0; j < int(ref.size()); ++j) m.emplace_back(j, j, 1.0f);
  EXPECT_EQ(inlierCells(m, {1, 1, 1, 1, 1}, ref, 400, 300), 4);  // (0,0), (3,3), (1,2), (0,3)
  EXPECT_EQ(inlierCells(m, {1, 1, 0, 0, 0}, ref, 400, 300), 1);  // outliers do not count
  EXPECT_EQ(inlierCells(m, {0, 0, 0, 0, 0}, ref, 400, 300), 0);
  // Every cell.
  std::vector<Keypoint> grid;
  std::vector<cv::DMatch> all;
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) {
      all.emplace_back(int(grid.size()), int(grid.size()), 1.0f);
      grid.push_back(at({50.0f + 100.0f * float(x), 30.0f + 75.0f * float(y)}));
    }
  EXPECT_EQ(inlierCells(all, std::vector<uchar>(all.size(), 1), grid, 400, 300), 16);
  EXPECT_THROW(inlierCells(m, {1, 1}, ref, 400, 300), std::invalid_argument);
  EXPECT_THROW(inlierCells(m, {1, 1, 1, 1, 1}, ref, 0, 300), std::invalid_argument);
  m[0].trainIdx = 9;
  EXPECT_THROW(inlierCells(m, {1, 1, 1, 1, 1}, ref, 400, 300), std::invalid_argument);
}

TEST(ReprojectionInliers, WithinTheThresholdOfTheirProjection) {
  const cv::Matx33d H(2, 0, 10, 0, 2, 20, 0, 0, 1);
  const std::vector<Keypoint> ref = {at({0, 0}), at({5, 5}), at({10, 0})};
  const std::vector<Keypoint> frame = {at({10, 20}), at({22.9f, 30}), at({33.1f, 30}), at({30, 20})};
  // Projections: (10, 20), (20, 30), (30, 20).
  const std::vector<cv::DMatch> m = {{0, 0, 1.0f}, {1, 1, 1.0f}, {2, 1, 1.0f}, {3, 2, 1.0f}, {0, 2, 1.0f}};
  EXPECT_EQ(reprojectionInliers(H, m, ref, frame, 3.0), (std::vector<uchar>{1, 1, 0, 1, 0}));
  EXPECT_EQ(reprojectionInliers(H, m, ref, frame, 20.0), (std::vector<uchar>{1, 1, 1, 1, 1}));
  EXPECT_THROW(reprojectionInliers(H, {{7, 0, 1.0f}}, ref, frame, 3.0), std::invalid_argument);
}

TEST(GuidedMatches, PairsEachProjectionWithItsNearestDescriptorOneToOne) {
  const Scene s;
  const std::vector<cv::DMatch> m =
      guidedMatches(s.frame, s.frame_descriptors, s.reference, s.reference_descriptors, s.H);
  ASSERT_EQ(m.size(), s.reference.size());
  for (size_t i = 1; i < m.size(); ++i) EXPECT_LT(m[i - 1].queryIdx, m[i].queryIdx);
  for (const cv::DMatch& d : m) {
    EXPECT_EQ(s.truth[size_t(d.queryIdx)], d.trainIdx) << "frame keypoint " << d.queryIdx;
    EXPECT_LT(d.distance, 60.0f);
    EXPECT_NEAR(d.distance,
                float(cv::norm(s.frame_descriptors.row(d.queryIdx), s.reference_descriptors.row(d.trainIdx))),
                1e-3f);
  }
  // The reference's descriptors as bytes (as an index stores them): the same pairs.
  cv::Mat bytes;
  s.reference_descriptors.convertTo(bytes, CV_8U);
  const std::vector<cv::DMatch> again = guidedMatches(s.frame, s.frame_descriptors, s.reference, bytes, s.H);
  ASSERT_EQ(again.size(), m.size());
  for (size_t i = 0; i < m.size(); ++i) {
    EXPECT_EQ(again[i].queryIdx, m[i].queryIdx);
    EXPECT_EQ(again[i].trainIdx, m[i].trainIdx);
  }
}

TEST(GuidedMatches, RadiusAndDistanceBound) {
  const Scene s;
  // A homography 40 px off: every projection lands away from its keypoint, and from the
  // exact copies 25 px away.
  cv::Matx33d shifted = cv::Matx33d(1, 0, 40, 0, 1, 0, 0, 0, 1) * s.H;
  EXPECT_TRUE(
      guidedMatches(s.frame, s.frame_descriptors, s.reference, s.reference_descriptors, shifted).empty());
  // The exact copies are found when the homography points at them.
  shifted = cv::Matx33d(1, 0, 25, 0, 1, 0, 0, 0, 1) * s.H;
  const std::vector<cv::DMatch> copies =
      guidedMatches(s.frame, s.frame_descriptors, s.reference, s.reference_descriptors, shifted);
  EXPECT_EQ(copies.size(), (s.reference.size() + 4) / 5);
  for (const cv::DMatch& d : copies) EXPECT_EQ(d.distance, 0.0f);
  // Descriptors noisier than the bound: nothing; a radius below the jitter: some lost.
  GuidedMatchOptions tight;
  tight.max_distance = 5;
  EXPECT_TRUE(
      guidedMatches(s.frame, s.frame_descriptors, s.reference, s.reference_descriptors, s.H, tight).empty());
  GuidedMatchOptions narrow;
  narrow.radius_px = 1;
  const size_t near =
      guidedMatches(s.frame, s.frame_descriptors, s.reference, s.reference_descriptors, s.H, narrow).size();
  EXPECT_GT(near, 0u);
  EXPECT_LT(near, s.reference.size() / 2);
}

TEST(GuidedMatches, EmptyInputsAndErrors) {
  const Scene s;
  EXPECT_TRUE(guidedMatches({}, cv::Mat(), s.reference, s.reference_descriptors, s.H).empty());
  EXPECT_TRUE(guidedMatches(s.frame, s.frame_descriptors, {}, cv::Mat(), s.H).empty());
  // A degenerate homography (everything at infinity) projects nothing.
  EXPECT_TRUE(guidedMatches(s.frame, s.frame_descriptors, s.reference, s.reference_descriptors,
                            cv::Matx33d(1, 0, 0, 0, 1, 0, 0, 0, 0))
                  .empty());
  EXPECT_THROW(
      guidedMatches(s.frame, s.frame_descriptors.rowRange(0, 3), s.reference, s.reference_descriptors, s.H),
      std::invalid_argument);
  EXPECT_THROW(
      guidedMatches(s.frame, s.frame_descriptors.colRange(0, 64), s.reference, s.reference_descriptors, s.H),
      std::invalid_argument);
  GuidedMatchOptions bad;
  bad.radius_px = 0;
  EXPECT_THROW(bad.check(), std::invalid_argument);
  bad = {};
  bad.max_distance = -1;
  EXPECT_THROW(guidedMatches(s.frame, s.frame_descriptors, s.reference, s.reference_descriptors, s.H, bad),
               std::invalid_argument);
}

}  // namespace
}  // namespace jaguar
