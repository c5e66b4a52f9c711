// Local features: SIFT keypoints and descriptors, behind one interface with a Vulkan and an
// OpenCV implementation whose descriptors are interchangeable.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <string>
#include <vector>

#include "runtime/sequence.hpp"

namespace jaguar {

/// Lowe's SIFT as OpenCV 4 implements it; every default is OpenCV's (cv::SIFT::create()).
struct SiftOptions {
  /// Keep at most this many keypoints, the strongest by response (0 = all). The paper's 1000.
  int max_features = 1000;
  /// Double the image before the first octave (OpenCV's firstOctave = -1): finds the small
  /// features a 400x533 frame needs, at 4x the pixels of the first octave.
  bool upsample = true;
  /// Scales sampled per octave (Lowe: 3).
  int octave_layers = 3;
  /// Blur of the base image of each octave (Lowe: 1.6).
  double sigma = 1.6;
  /// Blur the camera is assumed to have applied already (Lowe: 0.5).
  double input_blur = 0.5;
  /// Minimum |DoG| contrast, divided by octave_layers as OpenCV does (0.04).
  double contrast_threshold = 0.04;
  /// Maximum ratio of principal curvatures for the edge test (Lowe: 10).
  double edge_threshold = 10;
  // Fixed, as in OpenCV: 36-bin orientation histogram, extra orientations for peaks >= 0.8
  // of the maximum, 4x4 spatial x 8 orientation bins, clip at 0.2, renormalise to 512.

  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
  bool operator==(const SiftOptions&) const = default;
};

/// A keypoint in the coordinates of the input image, with OpenCV's conventions.
struct Keypoint {
  float x = 0, y = 0;  ///< position in pixels (pixel centres at integers)
  float size = 0;      ///< scale: diameter of the described region (cv::KeyPoint::size)
  float angle = 0;     ///< orientation in degrees [0, 360), counter-clockwise as OpenCV
  float response = 0;  ///< |DoG| contrast at the refined extremum
  int32_t octave = 0;  ///< packed as OpenCV: octave | layer << 8 | sub-layer << 16
};

/// Keypoints and their descriptors: row i of `descriptors` (CV_32F, N x 128, OpenCV's layout
/// and scale: integer values 0..255, unit norm before the x512 scaling) describes keypoint i.
struct Features {
  std::vector<Keypoint> keypoints;
  cv::Mat descriptors;
  int image_width = 0, image_height = 0;
  size_t size() const { return keypoints.size(); }
};

/// Squared L2 distance of two descriptors stored as 128 bytes (their integer values, exact).
inline int squaredDistanceBytes(const uint8_t* a, const uint8_t* b) {
  int sum = 0;
  for (int i = 0; i < 128; ++i) {
    const int d = int(a[i]) - int(b[i]);
    sum += d * d;
  }
  return sum;
}

std::vector<cv::KeyPoint> toCvKeypoints(const std::vector<Keypoint>& keypoints);
std::vector<Keypoint> fromCvKeypoints(const std::vector<cv::KeyPoint>& keypoints);

/// 8-bit grayscale view of an image: grey or colour (BGR/BGRA) 8-bit input. Throws
/// std::invalid_argument for empty images, images under 16 px on a side, over 4096 px on a
/// side, or other depths.
cv::Mat toGray8(const cv::Mat& image);

class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;
  /// Keypoints and descriptors of `image` (see toGray8 for what it accepts).
  virtual Features extract(const cv::Mat& image) = 0;
  virtual std::string name() const = 0;
  virtual const SiftOptions& options() const = 0;
  /// An independent extractor with the same options, for another thread; nullptr where one is
  /// not cheap to make (a device extractor owns kernels and buffers).
  virtual std::unique_ptr<FeatureExtractor> clone() const { return nullptr; }
  /// Times of the last extract() by stage (device timestamps or host clock), in ms.
  const std::vector<StageTime>& lastTimes() const { return times_; }

 protected:
  std::vector<StageTime> times_;
};

/// cv::SIFT with the same options: the oracle and the CPU backend.
class OpenCvSift : public FeatureExtractor {
 public:
  explicit OpenCvSift(const SiftOptions& options = {});
  Features extract(const cv::Mat& image) override;
  std::string name() const override { return "opencv-sift"; }
  const SiftOptions& options() const override { return options_; }
  std::unique_ptr<FeatureExtractor> clone() const override { return std::make_unique<OpenCvSift>(options_); }

 private:
  SiftOptions options_;
  cv::Ptr<cv::SIFT> sift_;
};

}  // namespace jaguar
