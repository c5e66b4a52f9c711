#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "pipeline/gaussian_blur.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class GaussianBlurTest : public test::VulkanTest {};

cv::Mat randomImage(int w, int h, uint64_t seed) {
  auto v = test::randomFloats(size_t(w) * h, seed, 0.0f, 255.0f);
  return cv::Mat(h, w, CV_32FC1, v.data()).clone();
}

TEST(GaussianWeights, AreNormalisedAndSymmetric) {
  for (double sigma : {0.5, 1.6, 3.2}) {
    auto w = gaussianWeights(sigma, gaussianRadius(sigma));
    double total = w[0];
    for (size_t k = 1; k < w.size(); ++k) {
      total += 2 * w[k];
      EXPECT_LT(w[k], w[k - 1]);
    }
    EXPECT_NEAR(total, 1.0, 1e-12);
  }
  EXPECT_THROW(gaussianRadius(0.0), std::invalid_argument);
  // OpenCV's rule for float images: ksize = round(8 sigma + 1) | 1.
  EXPECT_EQ(gaussianRadius(1.6), 7);
  EXPECT_EQ(gaussianRadius(1.2263), 5);
  EXPECT_EQ(gaussianRadius(1.5450), 6);  // ceil(4 sigma) would say 7
  EXPECT_EQ(gaussianRadius(3.0887), 13);
}

TEST(CpuGaussianBlur, MatchesOpenCvGaussianBlur) {
  cv::Mat img = randomImage(97, 61, 3);
  CpuGaussianBlur cpu;
  const double sigma = 1.6;
  const int r = gaussianRadius(sigma);
  cv::Mat want;
  cv::GaussianBlur(img, want, cv::Size(2 * r + 1, 2 * r + 1), sigma, sigma, cv::BORDER_REFLECT_101);
  EXPECT_LT(cv::norm(cpu.blur(img, sigma), want, cv::NORM_INF), 1e-3);
}

TEST_F(GaussianBlurTest, VulkanMatchesCpu) {
  VulkanGaussianBlur gpu(context());
  CpuGaussianBlur cpu;
  uint64_t seed = 10;
  // From 97 on, each row's end segments are read in quads (DeviceBlur's RowEdges) with pitch -
  // width 0 .. 7 (640, 167, 334, 301, 100, 203, 250, 97), one or two segments at each end; 41
  // at sigma 1.6 and 4.0, 5 and 1: per-pixel reflection.
  for (auto [w, h] : {std::pair{1, 1},
                      {1, 40},
                      {40, 1},
                      {5, 3},
                      {41, 9},
                      {97, 61},
                      {100, 7},
                      {167, 9},
                      {203, 37},
                      {250, 6},
                      {301, 5},
                      {334, 8},
                      {640, 480}})
    for (double sigma : {0.8, 1.6, 4.0}) {
      SCOPED_TRACE(testing::Message() << w << "x" << h << " sigma " << sigma);
      cv::Mat img = randomImage(w, h, seed++);
      cv::Mat a = gpu.blur(img, sigma), b = cpu.blur(img, sigma);
      ASSERT_EQ(a.size(), img.size());
      const double err = cv::norm(a, b, cv::NORM_L2) / std::max(1e-9, cv::norm(b, cv::NORM_L2));
      EXPECT_LT(err, 1e-5);
      EXPECT_TRUE(cv::checkRange(a, true, nullptr, -1e6, 1e6)) << "NaN or garbage in the output";
      ASSERT_EQ(gpu.lastTimes().size(), 1u);
    }
}

TEST_F(GaussianBlurTest, RejectsWrongInput) {
  VulkanGaussianBlur gpu(context());
  EXPECT_THROW(gpu.blur(cv::Mat(), 1.0), std::invalid_argument);
  EXPECT_THROW(gpu.blur(cv::Mat(4, 4, CV_8UC1, cv::Scalar(0)), 1.0), std::invalid_argument);
  EXPECT_THROW(gpu.blur(cv::Mat(4, 4, CV_32FC1, cv::Scalar(0)), -1.0), std::invalid_argument);
  EXPECT_THROW(gpu.blur(cv::Mat(4, 4, CV_32FC1, cv::Scalar(0)), 8.0), std::invalid_argument);  // radius 32
}

}  // namespace
}  // namespace jaguar
