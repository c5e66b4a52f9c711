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
/// Invocations per workgroup of the kernels whose jobs are lines x segments of an image (the
/// blur's passes, SIFT's polyphase and detection kernels), run as one 1D grid of invocations
/// (shaders/common.glsl's lineAndRow): a shape per device, never per image size, so that a
/// new frame size compiles nothing. Only a job's last workgroup idles lanes.
uint32_t lineWorkgroup(const DeviceInfo& device);

/// How images are stored for DeviceBlur.
enum class BlurStorage {
  Float32,  ///< one float per pixel (shaders/image/gaussian_blur.comp)
  Fixed16,  ///< round(value * 256) in 16 bits, values 0 .. 255.996 (gaussian_blur16.comp): half
            ///< the memory traffic, for pyramids of 8-bit images
};

/// Records separable Gaussian blurs on the device. One pipeline per (radius, pass), made on
/// first use: columns, and rows in three variants, one for the segments whose window lies
/// inside the row (read in chunks: quads, or octets with useOctets), one for each row's first
/// and last two segments (read in chunks, reflected at compile-time places), and one for the
/// border segments of rows too short for those (reflected per pixel). None depends on the
/// image's size.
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
  const Kernel& kernel(int radius, Pass pass);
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
