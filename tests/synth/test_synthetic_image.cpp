#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <vector>

#include "tools/synth/synthetic_image.hpp"

namespace jaguar::synth {
namespace {

bool identical(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

double meanAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  return cv::norm(a, b, cv::NORM_L1) / static_cast<double>(a.total() * a.channels());
}

double laplacianStdDev(const cv::Mat& bgr) {
  cv::Mat laplacian;
  cv::Laplacian(toGray(bgr), laplacian, CV_32F);
  cv::Scalar mean, stddev;
  cv::meanStdDev(laplacian, mean, stddev);
  return stddev[0];
}

// Determinant of the Jacobian of p -> H p by central differences, independent of the closed form.
double jacobianDeterminant(const cv::Matx33d& H, cv::Point2d p) {
  const double step = 1e-3;
  const cv::Point2d d_dx =
      (applyHomography(H, p + cv::Point2d(step, 0)) - applyHomography(H, p - cv::Point2d(step, 0))) /
      (2 * step);
  const cv::Point2d d_dy =
      (applyHomography(H, p + cv::Point2d(0, step)) - applyHomography(H, p - cv::Point2d(0, step))) /
      (2 * step);
  return d_dx.x * d_dy.y - d_dx.y * d_dy.x;
}

double homogeneousW(const cv::Matx33d& H, cv::Point2d p) { return H(2, 0) * p.x + H(2, 1) * p.y + H(2, 2); }

TextureOptions smallTexture(uint64_t seed) {
  TextureOptions options;
  options.width = 160;
  options.height = 120;
  options.shapes = 25;
  options.text_lines = 2;
  options.seed = seed;
  return options;
}

// ---------------------------------------------------------------------------------------------
// Rng

TEST(Rng, UsesTheStandardMersenneTwister) {
  // The standard fixes the 10000th output of a default-seeded (5489) std::mt19937_64.
  Rng rng(5489);
  uint64_t value = 0;
  for (int i = 0; i < 10000; ++i) value = rng.next();
  EXPECT_EQ(value, 9981545732273789042ull);
}

TEST(Rng, StreamIsPinned) {
  // Images are only reproducible across platforms and versions if these helpers never change.
  Rng rng(42);
  std::array<int64_t, 6> uniform_ints{};
  for (int64_t& value : uniform_ints) value = rng.uniformInt(-50, 50);
  const std::array<int64_t, 3> normals = {rng.normalFixed(), rng.normalFixed(), rng.normalFixed()};
  const std::array<int64_t, 6> expected_ints = {-18, 25, -8, 25, 40, 49};
  const std::array<int64_t, 3> expected_normals = {-57775, -70426, 63487};
  EXPECT_EQ(uniform_ints, expected_ints);
  EXPECT_EQ(normals, expected_normals);
}

TEST(Rng, UniformIntIsInRangeAndUniform) {
  Rng rng(7);
  std::array<int, 6> counts{};
  const int draws = 60000;
  for (int i = 0; i < draws; ++i) {
    const int64_t value = rng.uniformInt(-3, 2);
    ASSERT_GE(value, -3);
    ASSERT_LE(value, 2);
    ++counts[static_cast<size_t>(value + 3)];
  }
  // Each bucket expects 10000 with a standard deviation of ~91; 400 is over 4 sigma.
  for (int count : counts) EXPECT_NEAR(count, 10000, 400);
  // [INT64_MIN, 2^62) spans 3 * 2^62 values, which does not divide 2^64: without rejection, a
  // plain modulo would put half of the draws (not a third) in the lowest 2^62.
  const int64_t lowest = std::numeric_limits<int64_t>::min();
  const int64_t quarter_range = int64_t{1} << 62;
  int in_lowest_third = 0;
  for (int i = 0; i < 6000; ++i)
    in_lowest_third += rng.uniformInt(lowest, quarter_range - 1) < lowest + quarter_range;
  EXPECT_NEAR(in_lowest_third / 6000.0, 1.0 / 3, 0.03);
  EXPECT_EQ(rng.uniformInt(5, 5), 5);
  EXPECT_THROW(rng.uniformInt(2, 1), std::invalid_argument);
}

TEST(Rng, UniformRealAndNormalHaveTheRightMoments) {
  Rng rng(11);
  const int draws = 40000;
  double uniform_sum = 0, normal_sum = 0, normal_square_sum = 0;
  for (int i = 0; i < draws; ++i) {
    const double u = rng.uniform01();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    uniform_sum += u;
    const double n = rng.normal();
    normal_sum += n;
    normal_square_sum += n * n;
  }
  EXPECT_NEAR(uniform_sum / draws, 0.5, 0.01);
  EXPECT_NEAR(normal_sum / draws, 0.0, 0.03);
  EXPECT_NEAR(normal_square_sum / draws, 1.0, 0.04);
}

// ---------------------------------------------------------------------------------------------
// makeTexturedImage

TEST(TexturedImage, SameOptionsGiveByteIdenticalImages) {
  const TextureOptions defaults;
  EXPECT_TRUE(identical(makeTexturedImage(defaults), makeTexturedImage(defaults)));
  TextureOptions other = smallTexture(99);
  other.gradient_background = false;
  other.noise_sigma = 7.5;
  EXPECT_TRUE(identical(makeTexturedImage(other), makeTexturedImage(other)));
}

TEST(TexturedImage, DifferentSeedsGiveDifferentImages) {
  const cv::Mat first = makeTexturedImage(smallTexture(1));
  const cv::Mat second = makeTexturedImage(smallTexture(2));
  EXPECT_GT(meanAbsDiff(first, second), 20.0);
}

TEST(TexturedImage, HasTheRequestedSizeAndType) {
  TextureOptions options;
  options.width = 200;
  options.height = 150;
  const cv::Mat image = makeTexturedImage(options);
  EXPECT_EQ(image.cols, 200);
  EXPECT_EQ(image.rows, 150);
  EXPECT_EQ(image.type(), CV_8UC3);
}

TEST(TexturedImage, HasTextureAndPlentyOfFeatures) {
  const cv::Mat image = makeTexturedImage(TextureOptions{});
  ASSERT_EQ(image.size(), cv::Size(375, 500));

  // The threshold is meaningful: a bare gradient stays far below it.
  const double texture_threshold = 10.0;
  EXPECT_GT(laplacianStdDev(image), texture_threshold);
  TextureOptions bare;
  bare.shapes = 0;
  bare.text_lines = 0;
  bare.noise_sigma = 0;
  EXPECT_LT(laplacianStdDev(makeTexturedImage(bare)), 3.0);

  const cv::Mat gray = toGray(image);
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(gray, corners, 2000, 0.01, 3);
  EXPECT_GE(corners.size(), 200u);

  std::vector<cv::KeyPoint> keypoints;
  cv::SIFT::create()->detect(gray, keypoints);
  EXPECT_GE(keypoints.size(), 200u);
}

TEST(TexturedImage, OptionsAreHonoured) {
  TextureOptions flat = smallTexture(3);
  flat.shapes = 0;
  flat.text_lines = 0;
  flat.noise_sigma = 0;
  flat.gradient_background = false;
  cv::Scalar mean, stddev;
  cv::meanStdDev(makeTexturedImage(flat), mean, stddev);
  EXPECT_EQ(stddev, cv::Scalar::all(0));
  const cv::Scalar flat_colour = mean;

  TextureOptions noisy = flat;
  noisy.noise_sigma = 3.0;
  cv::meanStdDev(makeTexturedImage(noisy), mean, stddev);
  int unclipped_channels = 0;
  for (int channel = 0; channel < 3; ++channel) {
    // Noise on a channel near 0 or 255 is clipped and shrinks; only the others show sigma.
    if (flat_colour[channel] < 15 || flat_colour[channel] > 240) continue;
    EXPECT_NEAR(stddev[channel], 3.0, 0.2) << "channel " << channel;
    ++unclipped_channels;
  }
  EXPECT_GE(unclipped_channels, 1);

  TextureOptions gradient = flat;
  gradient.gradient_background = true;
  const cv::Mat smooth = makeTexturedImage(gradient);
  cv::meanStdDev(smooth, mean, stddev);
  EXPECT_GT(stddev[0] + stddev[1] + stddev[2], 5.0);
  EXPECT_LT(laplacianStdDev(smooth), 3.0);

  TextureOptions with_shapes = gradient;
  with_shapes.shapes = 30;
  EXPECT_GT(laplacianStdDev(makeTexturedImage(with_shapes)), 5.0);
}

TEST(TexturedImage, RejectsInvalidOptions) {
  TextureOptions options;
  options.width = 0;
  EXPECT_THROW(makeTexturedImage(options), std::invalid_argument);
  options = TextureOptions{};
  options.shapes = -1;
  EXPECT_THROW(makeTexturedImage(options), std::invalid_argument);
  options = TextureOptions{};
  options.noise_sigma = -1;
  EXPECT_THROW(makeTexturedImage(options), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Homographies

TEST(RandomHomography, CentresTheSourceAndKeepsItsScaleInRange) {
  const cv::Size src(375, 500);
  const cv::Point2d src_centre(187, 249.5);
  const WarpOptions options;
  double smallest_scale = 1e9, largest_scale = 0, largest_abs_angle = 0;
  for (const cv::Size dst : {cv::Size(375, 500), cv::Size(320, 240)}) {
    const cv::Point2d dst_centre((dst.width - 1) / 2.0, (dst.height - 1) / 2.0);
    for (uint64_t seed = 0; seed < 300; ++seed) {
      const cv::Matx33d H = randomHomography(src, dst, options, seed);
      const cv::Point2d centre = applyHomography(H, src_centre);
      EXPECT_NEAR(centre.x, dst_centre.x, 1e-9);
      EXPECT_NEAR(centre.y, dst_centre.y, 1e-9);

      const double scale = std::sqrt(jacobianDeterminant(H, src_centre));
      EXPECT_GE(scale, options.min_scale * (1 - 1e-6));
      EXPECT_LE(scale, options.max_scale * (1 + 1e-6));
      smallest_scale = std::min(smallest_scale, scale);
      largest_scale = std::max(largest_scale, scale);

      // Orientation of the image x axis at the centre, in degrees.
      const cv::Point2d axis =
          applyHomography(H, src_centre + cv::Point2d(1e-3, 0)) - applyHomography(H, src_centre);
      largest_abs_angle = std::max(largest_abs_angle, std::abs(std::atan2(axis.y, axis.x)) * 180 / CV_PI);
    }
  }
  // The draws span the options rather than clustering at one value.
  EXPECT_LT(smallest_scale, 0.55);
  EXPECT_GT(largest_scale, 1.8);
  EXPECT_GT(largest_abs_angle, 170.0);
}

TEST(RandomHomography, TranslationKeepsTheCentreInsideTheFrame) {
  const cv::Size src(375, 500), dst(300, 200);
  WarpOptions options;
  options.max_translation = 0.8;
  double largest_offset = 0;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    const cv::Point2d centre =
        applyHomography(randomHomography(src, dst, options, seed), cv::Point2d(187, 249.5));
    EXPECT_GE(centre.x, 0);
    EXPECT_LE(centre.x, dst.width - 1);
    EXPECT_GE(centre.y, 0);
    EXPECT_LE(centre.y, dst.height - 1);
    largest_offset = std::max(largest_offset, std::abs(centre.x - 149.5));
  }
  EXPECT_GT(largest_offset, 0.6 * 150);
}

TEST(RandomHomography, TiltIsBoundedByMaxPerspective) {
  const cv::Size src(375, 500);
  const std::array<cv::Point2d, 4> corners = {cv::Point2d(-0.5, -0.5), cv::Point2d(374.5, -0.5),
                                              cv::Point2d(-0.5, 499.5), cv::Point2d(374.5, 499.5)};
  const cv::Point2d centre(187, 249.5);
  WarpOptions options;
  options.max_perspective = 0.3;
  double strongest_tilt = 0;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    const cv::Matx33d H = randomHomography(src, src, options, seed);
    for (const cv::Point2d& corner : corners) {
      const double tilt = std::abs(homogeneousW(H, corner) / homogeneousW(H, centre) - 1);
      EXPECT_LE(tilt, 0.3 + 1e-9);
      strongest_tilt = std::max(strongest_tilt, tilt);
    }
  }
  EXPECT_GT(strongest_tilt, 0.25);

  options.max_perspective = 0;
  const cv::Matx33d affine = randomHomography(src, src, options, 5);
  EXPECT_EQ(affine(2, 0), 0.0);
  EXPECT_EQ(affine(2, 1), 0.0);
}

TEST(RandomHomography, IsDeterministicFromTheSeed) {
  const cv::Size src(375, 500), dst(320, 240);
  WarpOptions options;
  options.seed = 17;
  const cv::Matx33d first = randomHomography(src, dst, options);
  EXPECT_EQ(cv::norm(first, randomHomography(src, dst, options), cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(first, randomHomography(src, dst, WarpOptions{}, 17), cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(first, randomHomography(src, dst, options, 18), cv::NORM_INF), 1e-3);
}

TEST(RandomHomography, RejectsInvalidOptions) {
  const cv::Size size(100, 100);
  WarpOptions options;
  options.min_scale = 0;
  EXPECT_THROW(randomHomography(size, size, options), std::invalid_argument);
  options = WarpOptions{};
  options.min_scale = 2;
  options.max_scale = 1;
  EXPECT_THROW(randomHomography(size, size, options), std::invalid_argument);
  options = WarpOptions{};
  options.max_perspective = 0.95;
  EXPECT_THROW(randomHomography(size, size, options), std::invalid_argument);
  EXPECT_THROW(randomHomography(size, cv::Size(0, 10), WarpOptions{}), std::invalid_argument);
}

TEST(Similarity, MatchesOpenCvRotationConvention) {
  const cv::Size size(375, 500);
  const cv::Matx33d H = similarity(size, size, 30, 1.5);
  const cv::Mat expected = cv::getRotationMatrix2D(cv::Point2f(187, 249.5f), 30, 1.5);
  for (int row = 0; row < 2; ++row) {
    for (int col = 0; col < 3; ++col) EXPECT_NEAR(H(row, col), expected.at<double>(row, col), 1e-9);
  }
  EXPECT_EQ(H(2, 0), 0.0);
  EXPECT_EQ(H(2, 1), 0.0);

  const cv::Point2d centre =
      applyHomography(similarity(size, cv::Size(101, 51), -70, 0.5), cv::Point2d(187, 249.5));
  EXPECT_NEAR(centre.x, 50, 1e-9);
  EXPECT_NEAR(centre.y, 25, 1e-9);
}

TEST(ApplyHomography, MatchesPerspectiveTransform) {
  const cv::Matx33d H = randomHomography(cv::Size(375, 500), cv::Size(320, 240), WarpOptions{}, 3);
  const std::vector<cv::Point2d> points = {{0, 0}, {374, 0}, {100.25, 300.5}, {374, 499}};
  std::vector<cv::Point2d> expected;
  cv::perspectiveTransform(points, expected, cv::Mat(H));
  for (size_t i = 0; i < points.size(); ++i) {
    const cv::Point2d mapped = applyHomography(H, points[i]);
    EXPECT_NEAR(mapped.x, expected[i].x, 1e-9);
    EXPECT_NEAR(mapped.y, expected[i].y, 1e-9);
  }
}

// ---------------------------------------------------------------------------------------------
// warpImage

TEST(WarpImage, DotsLandWhereTheHomographyMapsThem) {
  // Gaussian dots (sigma 2 px) are sampled smoothly by bilinear interpolation at any scale in
  // range, so their centroid is a sub-pixel estimate of where the centre went. The tolerance is a
  // quarter pixel (the brief asks for 1 px; measured errors are under 0.1 px) so that a half-pixel
  // convention slip in warpImage or the homography would fail here.
  const cv::Size src_size(375, 500);
  cv::Mat dots(src_size, CV_8UC3, cv::Scalar::all(0));
  std::vector<cv::Point> centres;
  for (int y = 40; y < src_size.height - 30; y += 60) {
    for (int x = 40; x < src_size.width - 30; x += 60) centres.emplace_back(x, y);
  }
  for (const cv::Point& centre : centres) {
    for (int dy = -8; dy <= 8; ++dy) {
      for (int dx = -8; dx <= 8; ++dx) {
        const double value = 255 * std::exp(-(dx * dx + dy * dy) / 8.0);
        dots.at<cv::Vec3b>(centre + cv::Point(dx, dy)) = cv::Vec3b::all(cv::saturate_cast<uchar>(value));
      }
    }
  }
  const cv::Mat black(1, 1, CV_8UC3, cv::Scalar::all(0));
  WarpOptions options;
  options.min_scale = 0.7;
  options.max_scale = 1.5;
  const cv::Size dst_size(400, 400);
  const int window = 9;
  int checked = 0;
  for (uint64_t seed = 0; seed < 6; ++seed) {
    const cv::Matx33d H = randomHomography(src_size, dst_size, options, seed);
    const cv::Mat warped = toGray(warpImage(dots, H, dst_size, black));
    for (const cv::Point& centre : centres) {
      const cv::Point2d expected = applyHomography(H, centre);
      const cv::Point nearest(cvRound(expected.x), cvRound(expected.y));
      if (nearest.x < window || nearest.y < window || nearest.x >= dst_size.width - window ||
          nearest.y >= dst_size.height - window) {
        continue;
      }
      double weight = 0, sum_x = 0, sum_y = 0;
      for (int y = nearest.y - window; y <= nearest.y + window; ++y) {
        for (int x = nearest.x - window; x <= nearest.x + window; ++x) {
          const double value = warped.at<uchar>(y, x);
          weight += value;
          sum_x += value * x;
          sum_y += value * y;
        }
      }
      ASSERT_GT(weight, 1000) << "no dot near " << expected << " (seed " << seed << ")";
      EXPECT_NEAR(sum_x / weight, expected.x, 0.25) << "seed " << seed;
      EXPECT_NEAR(sum_y / weight, expected.y, 0.25) << "seed " << seed;
      ++checked;
    }
  }
  EXPECT_GE(checked, 40);
}

TEST(WarpImage, BackgroundFillsTheUncoveredPartAndTheEdgeIsBlended) {
  const cv::Mat src(100, 100, CV_8UC3, cv::Scalar(40, 80, 120));
  const cv::Size dst(200, 200);
  // Source pixel x lands on x + 10.5: destination column 10 samples source x = -0.5, half
  // covered.
  const cv::Matx33d shift(1, 0, 10.5, 0, 1, 20, 0, 0, 1);
  const cv::Mat on_grey = warpImage(src, shift, dst);
  ASSERT_EQ(on_grey.size(), dst);
  ASSERT_EQ(on_grey.type(), CV_8UC3);
  EXPECT_EQ(on_grey.at<cv::Vec3b>(0, 0), cv::Vec3b(128, 128, 128));
  EXPECT_EQ(on_grey.at<cv::Vec3b>(199, 199), cv::Vec3b(128, 128, 128));
  EXPECT_EQ(on_grey.at<cv::Vec3b>(70, 60), cv::Vec3b(40, 80, 120));
  const cv::Vec3b edge = on_grey.at<cv::Vec3b>(70, 10);
  EXPECT_NEAR(edge[0], (40 + 128) / 2.0, 1.0);
  EXPECT_NEAR(edge[2], (120 + 128) / 2.0, 1.0);

  const cv::Mat background(10, 10, CV_8UC3, cv::Scalar(200, 10, 30));
  const cv::Mat on_background = warpImage(src, shift, dst, background);
  EXPECT_EQ(on_background.at<cv::Vec3b>(0, 0), cv::Vec3b(200, 10, 30));
  EXPECT_EQ(on_background.at<cv::Vec3b>(70, 60), cv::Vec3b(40, 80, 120));

  // A grey source keeps its type; a colour background is converted to grey.
  const cv::Mat gray_src(100, 100, CV_8UC1, cv::Scalar(50));
  const cv::Mat gray_warped = warpImage(gray_src, shift, dst, background);
  ASSERT_EQ(gray_warped.type(), CV_8UC1);
  EXPECT_EQ(gray_warped.at<uchar>(70, 60), 50);
  EXPECT_NEAR(gray_warped.at<uchar>(0, 0), 0.114 * 200 + 0.587 * 10 + 0.299 * 30, 1.0);
}

// ---------------------------------------------------------------------------------------------
// degrade

TEST(Degrade, DefaultLeavesTheImageUnchanged) {
  const cv::Mat image = makeTexturedImage(smallTexture(4));
  const cv::Mat degraded = degrade(image, Degradation{});
  EXPECT_TRUE(identical(image, degraded));
  EXPECT_NE(image.data, degraded.data);
}

TEST(Degrade, JpegRoundTripChangesTheImageALittle) {
  const cv::Mat image = makeTexturedImage(smallTexture(5));
  Degradation jpeg;
  jpeg.jpeg_quality = 75;
  const cv::Mat compressed = degrade(image, jpeg);
  ASSERT_EQ(compressed.size(), image.size());
  ASSERT_EQ(compressed.type(), image.type());
  const double diff = meanAbsDiff(image, compressed);
  EXPECT_GT(diff, 0.1);
  EXPECT_LT(diff, 10.0);

  jpeg.jpeg_quality = 10;
  EXPECT_GT(meanAbsDiff(image, degrade(image, jpeg)), diff);

  const cv::Mat gray = toGray(image);
  const cv::Mat gray_compressed = degrade(gray, jpeg);
  EXPECT_EQ(gray_compressed.type(), CV_8UC1);
  EXPECT_EQ(gray_compressed.size(), gray.size());
}

TEST(Degrade, GainAndBiasAreApplied) {
  const cv::Mat image = makeTexturedImage(smallTexture(6));
  Degradation lighting;
  lighting.gain = 0.7;
  lighting.bias = 25;
  const cv::Mat lit = degrade(image, lighting);
  cv::Mat expected;
  image.convertTo(expected, CV_32F, 0.7, 25);
  cv::Mat lit_float;
  lit.convertTo(lit_float, CV_32F);
  EXPECT_LE(cv::norm(lit_float, expected, cv::NORM_INF), 0.5 + 1e-3);

  lighting.gain = 3;
  lighting.bias = 0;
  const cv::Mat saturated = degrade(image, lighting);
  for (int y = 0; y < image.rows; y += 7) {
    for (int x = 0; x < image.cols; x += 7) {
      const uchar in = image.at<cv::Vec3b>(y, x)[1];
      const uchar out = saturated.at<cv::Vec3b>(y, x)[1];
      EXPECT_EQ(out, in >= 85 ? 255 : 3 * in) << "at " << x << "," << y;
    }
  }
}

TEST(Degrade, NoiseHasTheRequestedSigmaAndFollowsTheSeed) {
  const cv::Mat flat(200, 200, CV_8UC1, cv::Scalar(128));
  Degradation noise;
  noise.noise_sigma = 4;
  const cv::Mat noisy = degrade(flat, noise);
  cv::Scalar mean, stddev;
  cv::meanStdDev(noisy, mean, stddev);
  EXPECT_NEAR(mean[0], 128, 0.2);
  EXPECT_NEAR(stddev[0], 4, 0.2);
  EXPECT_TRUE(identical(noisy, degrade(flat, noise)));
  noise.seed = 2;
  EXPECT_GT(meanAbsDiff(noisy, degrade(flat, noise)), 1.0);
}

TEST(Degrade, BlurRemovesFineDetail) {
  const cv::Mat image = makeTexturedImage(smallTexture(8));
  Degradation blur;
  blur.blur_sigma = 2;
  EXPECT_LT(laplacianStdDev(degrade(image, blur)), 0.3 * laplacianStdDev(image));
}

TEST(Degrade, RejectsInvalidParameters) {
  const cv::Mat image(10, 10, CV_8UC3, cv::Scalar::all(0));
  Degradation bad;
  bad.jpeg_quality = 101;
  EXPECT_THROW(degrade(image, bad), std::invalid_argument);
  bad = Degradation{};
  bad.blur_sigma = -1;
  EXPECT_THROW(degrade(image, bad), std::invalid_argument);
  EXPECT_THROW(degrade(cv::Mat(10, 10, CV_32FC1), Degradation{}), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// makeWarpedPair and helpers

TEST(WarpedPair, QueryHasTheRequestedSizeAndFollowsH) {
  const TextureOptions texture = smallTexture(9);
  WarpOptions warp;
  warp.out_width = 130;
  warp.out_height = 90;
  warp.seed = 4;
  const WarpedPair pair = makeWarpedPair(texture, warp, Degradation{});
  EXPECT_EQ(pair.reference.size(), cv::Size(160, 120));
  EXPECT_EQ(pair.query.size(), cv::Size(130, 90));
  EXPECT_EQ(pair.query.type(), CV_8UC3);
  EXPECT_TRUE(identical(pair.reference, makeTexturedImage(texture)));
  EXPECT_EQ(cv::norm(pair.H, randomHomography(cv::Size(160, 120), cv::Size(130, 90), warp), cv::NORM_INF),
            0.0);
  EXPECT_TRUE(identical(pair.query, warpImage(pair.reference, pair.H, cv::Size(130, 90))));

  Degradation jpeg;
  jpeg.jpeg_quality = 50;
  EXPECT_FALSE(identical(makeWarpedPair(texture, warp, jpeg).query, pair.query));

  const WarpedPair same_size = makeWarpedPair(texture, WarpOptions{}, Degradation{});
  EXPECT_EQ(same_size.query.size(), same_size.reference.size());
}

TEST(ToGray, UsesBt601Weights) {
  const cv::Mat pure_green(4, 4, CV_8UC3, cv::Scalar(0, 255, 0));
  const cv::Mat gray = toGray(pure_green);
  ASSERT_EQ(gray.type(), CV_8UC1);
  ASSERT_EQ(gray.size(), pure_green.size());
  EXPECT_EQ(gray.at<uchar>(0, 0), 150);  // 0.587 * 255
  EXPECT_EQ(toGray(cv::Mat(2, 2, CV_8UC3, cv::Scalar(255, 0, 0))).at<uchar>(1, 1), 29);
  const cv::Mat already_gray(3, 3, CV_8UC1, cv::Scalar(77));
  EXPECT_TRUE(identical(toGray(already_gray), already_gray));
}

}  // namespace
}  // namespace jaguar::synth
