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

uint32_t workgroupLines(uint32_t lines, const DeviceInfo& device) {
  if (!device.isCpu()) return 64;
  // Whole subgroups only: a workgroup of w lines runs as many lanes as one of w rounded up to
  // 8, and no fewer workgroups. The fewest lanes for all the lines; on a tie the larger.
  const uint32_t most = std::min({kMaxWorkgroupLines, device.max_compute_workgroup_invocations,
                                  device.max_compute_workgroup_size[0]});
  auto lanes = [&](uint32_t w) { return (lines + w - 1) / w * w; };
  uint32_t best = 8;
  for (uint32_t w = 16; w <= most; w += 8)
    if (lanes(w) <= lanes(best)) best = w;
  return best;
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

const Kernel& DeviceBlur::kernel(int radius, Pass pass, uint32_t lines, int edge_pad, int edge_segments) {
  const int key = (((edge_segments * 8 + edge_pad) * 32 + radius) * 4 + static_cast<int>(pass)) * 1024 +
                  static_cast<int>(lines);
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
         {lines, 1, 1},
         {static_cast<uint32_t>(radius), outputs_, pass != Pass::Column ? 1u : 0u,
          pass == Pass::RowInterior ? 1u : 0u, pass == Pass::RowEdges ? uint32_t(edge_pad) : ~0u,
          uint32_t(edge_segments), octets_ ? 1u : 0u}});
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
  const uint32_t W = static_cast<uint32_t>(width), H = static_cast<uint32_t>(height);
  const DeviceInfo& device = context_.device();
  const uint32_t row_lines = workgroupLines(H, device), row_groups = (H + row_lines - 1) / row_lines;

  // Rows: the segments whose window lies inside the row, [lo, hi), in the interior variant;
  // the others, [0, lo) and [hi, n), in the border variant. One dispatch when few are interior.
  const int O = static_cast<int>(outputs_), n = (width + O - 1) / O, C = chunk(),
            margin = (radius + C - 1) & ~(C - 1);
  if (n > 0xffff)  // segment indices travel in 16 bits
    throw std::invalid_argument("blur width " + std::to_string(width) + " is over the device blur's " +
                                std::to_string(0xffff * O) + " pixels");
  const int lo = (margin + O - 1) / O, hi = std::max(lo, (width - margin) / O);
  const int interior = std::min(hi, n) - lo;
  // The end segments in chunks (RowEdges), S at each end: the first S cover all that lies
  // before the interior, the last S (up to pitch - 1) meet the interior or overlap it (the same
  // sums, so the same values), and no window reaches the row's other end. S = 1 where that
  // suffices, else 2 (gaps of up to 2 segments: e.g. a 200-pixel row at radius 13).
  int edge_segments = 0;
  for (int S = 2; S >= 1; --S)
    if (lo <= S && width >= S * O + radius && pitch >= S * O + margin && hi * O >= pitch - S * O)
      edge_segments = S;
  if (interior >= kMinInteriorSegments) {
    push.segments = lo << 16;  // split 0, skip lo
    seq.dispatch(kernel(radius, Pass::RowInterior, row_lines), {src, tmp},
                 {row_groups, uint32_t(interior), 1}, push);
    if (edge_segments > 0) {
      push.segments = 0;
      seq.dispatch(kernel(radius, Pass::RowEdges, row_lines, pitch - width, edge_segments), {src, tmp},
                   {row_groups, 2, 1}, push);
    } else {
      push.segments = lo | (interior << 16);
      seq.dispatch(kernel(radius, Pass::RowBorder, row_lines), {src, tmp},
                   {row_groups, uint32_t(n - interior), 1}, push);
    }
  } else {
    seq.dispatch(kernel(radius, Pass::RowBorder, row_lines), {src, tmp}, {row_groups, uint32_t(n), 1}, push);
  }
  push.segments = 0;
  const uint32_t column_groups = (W + C - 1) / C, column_lines = workgroupLines(column_groups, device);
  seq.dispatch(kernel(radius, Pass::Column, column_lines), {tmp, dst},
               {(column_groups + column_lines - 1) / column_lines, (H + outputs_ - 1) / outputs_, 1}, push);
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
