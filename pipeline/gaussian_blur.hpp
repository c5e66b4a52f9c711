// Gaussian blur of a grayscale float image: the first stage of the SIFT pyramid, behind
// one interface with a Vulkan and a CPU (OpenCV) implementation.
#pragma once

#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

/// Half-width of the kernel for a sigma, as cv::GaussianBlur picks it for float images with
/// ksize 0: ksize = round(8 sigma + 1) | 1. Both implementations use the same taps.
int gaussianRadius(double sigma);
/// The largest radius the device kernel takes (its weights travel as push constants).
inline constexpr int kMaxBlurRadius = 27;
/// Normalised weights w[0..radius] of the symmetric kernel (w[0] is the centre), in double
/// so both implementations start from the same numbers.
std::vector<double> gaussianWeights(double sigma, int radius);
/// The weights w[0 .. gaussianRadius(sigma)] as the device kernels take them (floats): one
/// source for every kernel that must match the blur bit for bit.
std::vector<float> deviceBlurWeights(double sigma);
/// Lines (rows, columns, runs of pixels) per workgroup for a pass over `lines` of them. On CPU
/// devices the multiple of 8 (up to kMaxWorkgroupLines and the device's limits) that leaves the
/// fewest lanes idle, CPU drivers running a workgroup as whole subgroups of 8 lanes, the larger
/// on a tie (a workgroup is a call: where none were idle, 16 took 5% longer than 64 at
/// 1536x1024): all 100 runs of a row in one workgroup of 104 idle 4 lanes, where 16 a
/// workgroup idled 12 and 64 idled 28. On lavapipe at 400x533 that took SIFT's detection 4.26
/// -> 3.61 ms and its pyramid 11.8 -> 11.0 against the better of 16 and 64. Multiples of 8
/// lose nothing to other sizes and keep the kernels' variants (each a pipeline to compile) few.
/// 64 on GPUs. 256, not 128: a landscape photo at 400x533 has rows of 133 runs (136 lanes in
/// one workgroup, 144 in two): detection 3.51-3.65 ms against 3.75-3.80.
inline constexpr uint32_t kMaxWorkgroupLines = 256;
uint32_t workgroupLines(uint32_t lines, const DeviceInfo& device);

/// How images are stored for DeviceBlur.
enum class BlurStorage {
  Float32,  ///< one float per pixel (shaders/image/gaussian_blur.comp)
  Fixed16,  ///< round(value * 256) in 16 bits, values 0 .. 255.996 (gaussian_blur16.comp): half
            ///< the memory traffic, for pyramids of 8-bit images
};

/// Records separable Gaussian blurs on the device. One pipeline per (radius, pass), made on
/// first use: columns, and rows in three variants, one for the segments whose window lies
/// inside the row (read in chunks: quads, or octets with useOctets), one for each row's first
/// and last segments (read in chunks, the reflection's indices constants: one pipeline per
/// pitch - width too), and one for the border segments of rows too short for those (reflected
/// per pixel).
class DeviceBlur {
 public:
  /// Outputs per invocation: 16 on CPU devices (loads are gathers there), 4 on GPUs (useOutputs).
  explicit DeviceBlur(Context& context, BlurStorage storage = BlurStorage::Float32);
  /// Bytes of a width x height image with this pitch in this storage.
  uint64_t imageBytes(int pitch, int height) const {
    return uint64_t(pitch) * height * (storage_ == BlurStorage::Fixed16 ? 2 : 4);
  }
  /// Both passes of a blur of a width x height float image whose rows are `pitch` floats
  /// apart (pitch: a multiple of 8, at least width; see pitchFor): src -> tmp (rows), tmp ->
  /// dst (columns). Throws std::invalid_argument when the radius exceeds kMaxBlurRadius or
  /// the pitch is wrong.
  void record(Sequence& seq, BufferRange src, BufferRange tmp, BufferRange dst, int width, int height,
              int pitch, double sigma);
  /// The pitch images blurred here need: width rounded up to a multiple of 8 (the row pass
  /// stores 8 pixels at a time on CPU devices).
  static int pitchFor(int width) { return (width + 7) / 8 * 8; }
  uint32_t outputsPerInvocation() const { return outputs_; }
  /// Outputs per invocation, 4, 8 or 16, in place of the device's default: another device's
  /// shape (tests run the GPUs' 4 on CPU drivers; the results are the same). Octet reads
  /// follow the default rule for the new count (on for 16-bit storage and a multiple of 8).
  void useOutputs(uint32_t outputs);
  /// Pixels per source fetch of the row and column passes (gaussian_blur.glsl's CHUNK): 8 with
  /// useOctets, else 4.
  int chunk() const { return octets_ ? 8 : 4; }
  /// Fixed16 only, and where the row segments hold whole octets (8 outputs per invocation: CPU
  /// devices, where it is the default): the passes read 8 pixels per fetch (16-byte texels),
  /// half the fetches of quads; the same results. Throws std::invalid_argument elsewhere.
  void useOctets(bool octets);
  /// Fixed16 only: 64-bit stores (gaussian_blur16_store64.comp), half the store components,
  /// which CPU drivers store one by one; the default on CPU devices with shaderInt64. Throws
  /// std::invalid_argument on a device without shaderInt64.
  void useStore64(bool store64);

 private:
  enum class Pass { Column, RowBorder, RowInterior, RowEdges };
  /// `lines` per workgroup (workgroupLines); RowEdges only: `edge_pad` = pitch - width (0 .. 7),
  /// `edge_segments` per end of a row.
  const Kernel& kernel(int radius, Pass pass, uint32_t lines, int edge_pad = 0, int edge_segments = 1);
  Context& context_;
  BlurStorage storage_;
  uint32_t outputs_ = 0;  // set by useOutputs
  bool store64_ = false;
  bool octets_ = false;
  std::map<int, std::shared_ptr<const Kernel>> kernels_;
};

/// Blurs CV_32FC1 images. Implementations report the time of their last call by stage.
class GaussianBlur {
 public:
  virtual ~GaussianBlur() = default;
  /// `image`: CV_32FC1, at least 1x1. Returns a new CV_32FC1 image of the same size.
  virtual cv::Mat blur(const cv::Mat& image, double sigma) = 0;
  virtual std::string name() const = 0;
  /// Stage times (ms) of the last blur(): device timestamps on Vulkan, host clock on CPU.
  const std::vector<StageTime>& lastTimes() const { return times_; }

 protected:
  std::vector<StageTime> times_;
};

/// cv::GaussianBlur with the same kernel and BORDER_REFLECT_101.
class CpuGaussianBlur : public GaussianBlur {
 public:
  cv::Mat blur(const cv::Mat& image, double sigma) override;
  std::string name() const override { return "cpu (OpenCV)"; }
};

/// Two dispatches (rows, then columns) of shaders/image/gaussian_blur.comp.
class VulkanGaussianBlur : public GaussianBlur {
 public:
  explicit VulkanGaussianBlur(Context& context);
  cv::Mat blur(const cv::Mat& image, double sigma) override;
  std::string name() const override { return "vulkan (" + context_.device().name + ")"; }

 private:
  void ensureCapacity(size_t pixels);
  Context& context_;
  DeviceBlur blur_;
  Sequence sequence_;
  Buffer src_, tmp_, dst_;  // reused across calls; grown on demand
};

}  // namespace jaguar
