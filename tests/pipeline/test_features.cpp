#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "pipeline/features.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar {
namespace {

TEST(SiftOptions, DefaultsAreOpenCvsAndChecked) {
  SiftOptions o;
  EXPECT_NO_THROW(o.check());
  EXPECT_EQ(o.max_features, 1000);
  EXPECT_EQ(o.octave_layers, 3);
  EXPECT_DOUBLE_EQ(o.sigma, 1.6);
  EXPECT_DOUBLE_EQ(o.contrast_threshold, 0.04);
  EXPECT_DOUBLE_EQ(o.edge_threshold, 10);
  o.sigma = 0;
  EXPECT_THROW(o.check(), std::invalid_argument);
  o = {};
  o.input_blur = 2.0;
  EXPECT_THROW(o.check(), std::invalid_argument);
}

TEST(ToGray8, AcceptsGreyAndColourRejectsTheRest) {
  cv::Mat bgr(20, 30, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::Mat g = toGray8(bgr);
  EXPECT_EQ(g.type(), CV_8UC1);
  EXPECT_EQ(g.size(), bgr.size());
  EXPECT_EQ(toGray8(g).data, g.data);  // grey passes through without a copy
  EXPECT_EQ(toGray8(cv::Mat(20, 30, CV_8UC4, cv::Scalar::all(1))).type(), CV_8UC1);
  for (const cv::Mat& bad : {cv::Mat(), cv::Mat(15, 100, CV_8UC1), cv::Mat(100, 10, CV_8UC1),
                             cv::Mat(20, 20, CV_32FC1), cv::Mat(20, 20, CV_8UC2), cv::Mat(4097, 20, CV_8UC1)})
    EXPECT_THROW(toGray8(bad), std::invalid_argument) << bad.cols << "x" << bad.rows;
}

TEST(OpenCvSift, FindsFeaturesWithTheDocumentedLayout) {
  synth::TextureOptions t;
  t.seed = 3;
  cv::Mat img = synth::makeTexturedImage(t);
  OpenCvSift sift;
  Features f = sift.extract(img);
  ASSERT_GT(f.size(), 200u);
  EXPECT_LE(f.size(), 1000u + 10u);  // retainBest keeps ties with the 1000th
  EXPECT_EQ(f.descriptors.rows, static_cast<int>(f.size()));
  EXPECT_EQ(f.descriptors.cols, 128);
  EXPECT_EQ(f.descriptors.type(), CV_32F);
  EXPECT_EQ(f.image_width, img.cols);
  double max_value = 0;
  cv::minMaxLoc(f.descriptors, nullptr, &max_value);
  EXPECT_LE(max_value, 255.0);
  for (const auto& k : f.keypoints) {
    ASSERT_GE(k.x, 0);
    ASSERT_LT(k.x, img.cols);
    ASSERT_GE(k.angle, 0);
    ASSERT_LT(k.angle, 360);
    ASSERT_GT(k.size, 0);
  }
  // Round trip through cv::KeyPoint.
  auto back = fromCvKeypoints(toCvKeypoints(f.keypoints));
  EXPECT_EQ(back[0].octave, f.keypoints[0].octave);
  EXPECT_EQ(back[0].x, f.keypoints[0].x);
}

TEST(OpenCvSift, FlatImageHasNoFeaturesAndAnEmptyDescriptorMatrix) {
  OpenCvSift sift;
  Features f = sift.extract(cv::Mat(64, 64, CV_8UC1, cv::Scalar(128)));
  EXPECT_EQ(f.size(), 0u);
  EXPECT_EQ(f.descriptors.cols, 128);
  EXPECT_EQ(f.descriptors.rows, 0);
}

TEST(OpenCvSift, RefusesWhatOpenCvCannotDo) {
  SiftOptions o;
  o.upsample = false;
  EXPECT_THROW(OpenCvSift{o}, std::invalid_argument);
}

}  // namespace
}  // namespace jaguar
