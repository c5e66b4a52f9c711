#include "pipeline/features.hpp"

#include <chrono>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace jaguar {

void SiftOptions::check() const {
  auto fail = [](const std::string& what) { throw std::invalid_argument("SIFT option " + what); };
  if (max_features < 0) fail("max_features must be >= 0");
  if (octave_layers < 1 || octave_layers > 8) fail("octave_layers must be in 1..8");
  if (!(sigma > 0)) fail("sigma must be positive");
  if (!(input_blur >= 0) || input_blur >= sigma) fail("input_blur must be in [0, sigma)");
  if (!(contrast_threshold >= 0)) fail("contrast_threshold must be >= 0");
  if (!(edge_threshold > 0)) fail("edge_threshold must be positive");
}

std::vector<cv::KeyPoint> toCvKeypoints(const std::vector<Keypoint>& keypoints) {
  std::vector<cv::KeyPoint> out;
  out.reserve(keypoints.size());
  for (const auto& k : keypoints) out.emplace_back(k.x, k.y, k.size, k.angle, k.response, k.octave);
  return out;
}

std::vector<Keypoint> fromCvKeypoints(const std::vector<cv::KeyPoint>& keypoints) {
  std::vector<Keypoint> out;
  out.reserve(keypoints.size());
  for (const auto& k : keypoints) out.push_back({k.pt.x, k.pt.y, k.size, k.angle, k.response, k.octave});
  return out;
}

cv::Mat toGray8(const cv::Mat& image) {
  if (image.empty()) throw std::invalid_argument("the image is empty");
  if (image.cols < 16 || image.rows < 16)
    throw std::invalid_argument("the image is " + std::to_string(image.cols) + "x" +
                                std::to_string(image.rows) + "; features need at least 16x16 pixels");
  if (image.cols > 4096 || image.rows > 4096)
    throw std::invalid_argument("the image is " + std::to_string(image.cols) + "x" +
                                std::to_string(image.rows) +
                                "; at most 4096x4096 is supported: downscale it first");
  if (image.depth() != CV_8U) throw std::invalid_argument("the image must have 8-bit channels");
  switch (image.channels()) {
    case 1:
      return image;
    case 3: {
      cv::Mat gray;
      cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
      return gray;
    }
    case 4: {
      cv::Mat gray;
      cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
      return gray;
    }
    default:
      throw std::invalid_argument("the image must have 1, 3 or 4 channels");
  }
}

OpenCvSift::OpenCvSift(const SiftOptions& options) : options_(options) {
  options.check();
  if (!options.upsample)
    throw std::invalid_argument(
        "OpenCV's SIFT always doubles the image for its first octave; upsample = false is a VulkanSift "
        "option");
  sift_ = cv::SIFT::create(options.max_features, options.octave_layers, options.contrast_threshold,
                           options.edge_threshold, options.sigma);
}

Features OpenCvSift::extract(const cv::Mat& image) {
  const cv::Mat gray = toGray8(image);
  const auto t0 = std::chrono::steady_clock::now();
  Features f;
  f.image_width = gray.cols;
  f.image_height = gray.rows;
  std::vector<cv::KeyPoint> keypoints;
  sift_->detectAndCompute(gray, cv::noArray(), keypoints, f.descriptors);
  f.keypoints = fromCvKeypoints(keypoints);
  if (f.descriptors.empty()) f.descriptors = cv::Mat(0, 128, CV_32F);
  times_ = {
      {"sift", std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count()}};
  return f;
}

}  // namespace jaguar
