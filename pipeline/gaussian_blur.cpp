#include "pipeline/gaussian_blur.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <jaguar/shaders.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace jaguar {

namespace {
// Fewer interior row segments than this are not worth a second dispatch.
constexpr int kMinInteriorSegments = 4;
}  // namespace

int gaussianRadius(double sigma) {
  if (!(sigma > 0)) throw std::invalid_argument("Gaussian sigma must be positive");
  return (static_cast<int>(std::lrint(sigma * 8.0 + 1.0)) | 1) / 2;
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

std::vector<float> deviceBlurWeights(double sigma) {
  const std::vector<double> w = gaussianWeights(sigma, gaussianRadius(sigma));
  return std::vector<float>(w.begin(), w.end());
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

DeviceBlur::DeviceBlur(Context& context, BlurStorage storage) : context_(context), storage_(storage) {
  const DeviceInfo& dev = context.device();
  useOutputs(dev.isCpu() ? 16 : 4);
  if (storage == BlurStorage::Fixed16) useStore64(dev.isCpu() && dev.shader_int64);
}

uint32_t lineWorkgroup(const DeviceInfo& device) {
  // CPU drivers run a workgroup as whole subgroups (8 lanes on lavapipe) in one call.
  return std::min(64u, device.max_compute_workgroup_invocations);
}

void DeviceBlur::useOutputs(uint32_t outputs) {
  if (outputs != 4 && outputs != 8 && outputs != 16)
    throw std::invalid_argument("blur outputs per invocation must be 4, 8 or 16 (got " +
                                std::to_string(outputs) + ")");
  kernels_.clear();
  outputs_ = outputs;
  octets_ = storage_ == BlurStorage::Fixed16 && outputs_ % 8 == 0;
}

void DeviceBlur::useOctets(bool octets) {
  if (octets && (storage_ != BlurStorage::Fixed16 || outputs_ % 8 != 0))
    throw std::invalid_argument(
        "octet blur reads need 16-bit storage and a multiple of 8 outputs per invocation");
  if (octets != octets_) kernels_.clear();
  octets_ = octets;
}

void DeviceBlur::useStore64(bool store64) {
  if (store64 && !context_.device().shader_int64)
    throw std::invalid_argument("64-bit blur stores need shaderInt64, which " + context_.device().name +
                                " lacks");
  if (store64 && storage_ != BlurStorage::Fixed16)
    throw std::invalid_argument("64-bit blur stores are for 16-bit storage");
  if (store64 != store64_) kernels_.clear();
  store64_ = store64;
}

const Kernel& DeviceBlur::kernel(int radius, Pass pass) {
  const int key = radius * 4 + static_cast<int>(pass);
  const bool fixed16 = storage_ == BlurStorage::Fixed16;
  auto& k = kernels_[key];
  if (!k)
    k = context_.kernel(
        {store64_  ? "gaussian_blur16_store64"
         : fixed16 ? "gaussian_blur16"
                   : "gaussian_blur",
         store64_  ? shaders::image_gaussian_blur16_store64
         : fixed16 ? shaders::image_gaussian_blur16
                   : shaders::image_gaussian_blur,
         // 16-bit: one pixel (LOAD1) from a 4-byte texel, else a chunk (LOAD4, LOAD8) from 8 or 16
         {!fixed16 || pass == Pass::RowBorder ? Access::Texels
          : chunk() == 8                      ? Access::Texels4
                                              : Access::Texels2,
          Access::Write},
         sizeof(int32_t) * 4 + sizeof(float) * (kMaxBlurRadius + 1),
         {lineWorkgroup(context_.device()), 1, 1},
         {static_cast<uint32_t>(radius), outputs_, pass != Pass::Column ? 1u : 0u,
          pass == Pass::RowInterior ? 1u : 0u, pass == Pass::RowEdges ? 1u : 0u, octets_ ? 1u : 0u}});
  return *k;
}

void DeviceBlur::record(Sequence& seq, BufferRange src, BufferRange tmp, BufferRange dst, int width,
                        int height, int pitch, double sigma) {
  const int radius = gaussianRadius(sigma);
  if (radius > kMaxBlurRadius)
    throw std::invalid_argument("Gaussian sigma " + std::to_string(sigma) + " needs radius " +
                                std::to_string(radius) + "; the device blur takes at most " +
                                std::to_string(kMaxBlurRadius));
  if (pitch < width || pitch % 8)
    throw std::invalid_argument("blur pitch " + std::to_string(pitch) +
                                " must be a multiple of 8 and >= the width");
  struct {
    int32_t width, height, pitch, segments;  // segments: split | skip << 16 (gaussian_blur.glsl)
    float weights[kMaxBlurRadius + 1];
  } push{width, height, pitch, 0, {}};
  const std::vector<float> w = deviceBlurWeights(sigma);
  std::copy(w.begin(), w.end(), push.weights);
  const uint64_t H = static_cast<uint64_t>(height);

  // Rows: the segments whose window lies inside the row, [lo, hi), in the interior variant;
  // the others, [0, lo) and [hi, n), in the border variant. One dispatch when few are interior.
  const int O = static_cast<int>(outputs_), n = (width + O - 1) / O, C = chunk(),
            margin = (radius + C - 1) & ~(C - 1);
  if (n > 0xffff)  // segment indices travel in 16 bits
    throw std::invalid_argument("blur width " + std::to_string(width) + " is over the device blur's " +
                                std::to_string(0xffff * O) + " pixels");
  const int lo = (margin + O - 1) / O, hi = std::max(lo, (width - margin) / O);
  const int interior = std::min(hi, n) - lo;
  // The end segments (RowEdges), two at each end (gaussian_blur.glsl's rowEnds): the first two
  // cover all that lies before the interior, the last two (up to the pitch) meet the interior
  // or overlap it (the same sums, so the same values), no window reaches the row's other end,
  // and what each end reads lies in its row.
  constexpr int S = 2;
  const int edge_pixels = (S * O + radius + 7 + C - 1) / C * C;
  const bool edges = lo <= S && width >= S * O + radius && pitch >= edge_pixels && hi * O >= pitch - S * O;
  auto rows = [&](Pass pass, uint64_t segments) {
    const Kernel& k = kernel(radius, pass);
    seq.dispatch(k, {src, tmp}, k.gridFor(H * segments), push);
  };
  if (interior >= kMinInteriorSegments) {
    push.segments = lo << 16;  // split 0, skip lo
    rows(Pass::RowInterior, uint64_t(interior));
    if (edges) {
      push.segments = 0;
      rows(Pass::RowEdges, 2);
    } else {
      push.segments = lo | (interior << 16);
      rows(Pass::RowBorder, uint64_t(n - interior));
    }
  } else {
    rows(Pass::RowBorder, uint64_t(n));
  }
  push.segments = 0;
  const uint64_t column_groups = (uint64_t(width) + C - 1) / C;
  const Kernel& columns = kernel(radius, Pass::Column);
  seq.dispatch(columns, {tmp, dst}, columns.gridFor(column_groups * ((H + outputs_ - 1) / outputs_)), push);
}

VulkanGaussianBlur::VulkanGaussianBlur(Context& context)
    : context_(context), blur_(context), sequence_(context) {}

void VulkanGaussianBlur::ensureCapacity(size_t pixels) {
  const uint64_t bytes = pixels * sizeof(float);
  if (!src_ || src_.size() < bytes) {
    src_ = Buffer(context_, bytes, MemoryUsage::Device, "blur input");
    tmp_ = Buffer(context_, bytes, MemoryUsage::Device, "blur rows");
    dst_ = Buffer(context_, bytes, MemoryUsage::Device, "blur output");
  }
}

cv::Mat VulkanGaussianBlur::blur(const cv::Mat& image, double sigma) {
  requireFloatImage(image);
  gaussianRadius(sigma);  // validates sigma before any work
  const int pitch = DeviceBlur::pitchFor(image.cols);
  cv::Mat padded(image.rows, pitch, CV_32FC1, cv::Scalar(0));
  image.copyTo(padded(cv::Rect(0, 0, image.cols, image.rows)));
  const uint64_t bytes = padded.total() * sizeof(float);
  ensureCapacity(padded.total());
  upload(context_, src_, padded.ptr<float>(), bytes);
  sequence_.begin();
  sequence_.timestamp("start");
  blur_.record(sequence_, BufferRange(src_, 0, bytes), BufferRange(tmp_, 0, bytes),
               BufferRange(dst_, 0, bytes), image.cols, image.rows, pitch, sigma);
  sequence_.timestamp("blur");
  sequence_.eval();
  times_ = sequence_.stageTimes();
  download(context_, dst_, padded.ptr<float>(), bytes);
  return padded(cv::Rect(0, 0, image.cols, image.rows)).clone();
}

}  // namespace jaguar
