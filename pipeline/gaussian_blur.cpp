#include "pipeline/gaussian_blur.hpp"

#include <chrono>
#include <cmath>
#include <jaguar/shaders.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace jaguar {

int gaussianRadius(double sigma) {
  if (!(sigma > 0)) throw std::invalid_argument("Gaussian sigma must be positive");
  return static_cast<int>(std::ceil(4.0 * sigma));
}

std::vector<double> gaussianWeights(double sigma, int radius) {
  std::vector<double> w(radius + 1);
  double total = 0;
  for (int k = 0; k <= radius; ++k) {
    w[k] = std::exp(-0.5 * k * k / (sigma * sigma));
    total += k ? 2 * w[k] : w[k];
  }
  for (double& v : w) v /= total;
  return w;
}

namespace {
void requireFloatImage(const cv::Mat& image) {
  if (image.empty() || image.type() != CV_32FC1)
    throw std::invalid_argument("blur needs a non-empty single-channel float (CV_32FC1) image");
}
}  // namespace

cv::Mat CpuGaussianBlur::blur(const cv::Mat& image, double sigma) {
  requireFloatImage(image);
  const auto t0 = std::chrono::steady_clock::now();
  const int radius = gaussianRadius(sigma);
  const std::vector<double> half = gaussianWeights(sigma, radius);
  cv::Mat kernel(2 * radius + 1, 1, CV_64F);
  for (int k = -radius; k <= radius; ++k) kernel.at<double>(k + radius) = half[std::abs(k)];
  cv::Mat out;
  cv::sepFilter2D(image, out, CV_32F, kernel, kernel, cv::Point(-1, -1), 0, cv::BORDER_REFLECT_101);
  times_ = {
      {"blur", std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count()}};
  return out;
}

VulkanGaussianBlur::VulkanGaussianBlur(Context& context)
    : context_(context),
      kernel_(context.kernel({"gaussian_blur",
                              shaders::image_gaussian_blur,
                              {Access::Read, Access::Write, Access::Read},
                              16,
                              {16, 16, 1},
                              {}})),
      sequence_(context) {}

void VulkanGaussianBlur::ensureCapacity(size_t pixels, size_t taps) {
  const uint64_t bytes = pixels * sizeof(float);
  if (!src_ || src_.size() < bytes) {
    src_ = Buffer(context_, bytes, MemoryUsage::Device, "blur input");
    tmp_ = Buffer(context_, bytes, MemoryUsage::Device, "blur rows");
    dst_ = Buffer(context_, bytes, MemoryUsage::Device, "blur output");
  }
  if (!weights_ || weights_.size() < taps * sizeof(float))
    weights_ = Buffer(context_, taps * sizeof(float), MemoryUsage::Device, "blur weights");
}

cv::Mat VulkanGaussianBlur::blur(const cv::Mat& image, double sigma) {
  requireFloatImage(image);
  const int radius = gaussianRadius(sigma);
  const std::vector<double> w64 = gaussianWeights(sigma, radius);
  const std::vector<float> w(w64.begin(), w64.end());
  const cv::Mat src = image.isContinuous() ? image : image.clone();
  const size_t pixels = src.total();
  ensureCapacity(pixels, w.size());
  upload(context_, src_, src.ptr<float>(), pixels * sizeof(float));
  upload<float>(context_, weights_, w);

  struct {
    int32_t width, height, radius, horizontal;
  } rows{src.cols, src.rows, radius, 1}, cols{src.cols, src.rows, radius, 0};
  const Groups groups{(static_cast<uint32_t>(src.cols) + 15) / 16,
                      (static_cast<uint32_t>(src.rows) + 15) / 16, 1};
  sequence_.begin();
  sequence_.timestamp("start");
  sequence_.dispatch(*kernel_, {src_, tmp_, weights_}, groups, rows);
  sequence_.timestamp("blur rows");
  sequence_.dispatch(*kernel_, {tmp_, dst_, weights_}, groups, cols);
  sequence_.timestamp("blur columns");
  sequence_.eval();
  times_ = sequence_.stageTimes();

  cv::Mat out(src.size(), CV_32FC1);
  download(context_, dst_, out.ptr<float>(), pixels * sizeof(float));
  return out;
}

}  // namespace jaguar
