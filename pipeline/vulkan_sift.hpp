// SIFT on the Vulkan device: the whole of Lowe's pipeline as compute kernels in one
// submission, with keypoint counts kept on the device until the end (shaders/sift/).
#pragma once

#include <memory>
#include <vector>

#include "pipeline/features.hpp"
#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

/// OpenCV's SIFT, step for step, on the device. Descriptors are interchangeable with
/// OpenCvSift's. Limits: octave_layers <= 3; every pyramid level must fit the device's
/// maxStorageBufferRange (lavapipe, 128 MiB: up to 2896x2896 with upsampling).
class VulkanSift : public FeatureExtractor {
 public:
  /// `capacity`: keypoints the device lists hold before orientation and after it; more are
  /// counted and dropped (Features then has fewer than found, and lastDropped() says how many).
  explicit VulkanSift(Context& context, const SiftOptions& options = {}, uint32_t capacity = 32768);
  ~VulkanSift() override;

  Features extract(const cv::Mat& image) override;
  std::string name() const override { return "vulkan-sift"; }
  const SiftOptions& options() const override { return options_; }
  /// Keypoints the last extract() lost to the capacity (0 normally).
  uint32_t lastDropped() const { return dropped_; }

 private:
  struct Octave {
    int width = 0, height = 0;
    Buffer levels;                        // octave_layers + 3 Gaussian levels at aligned offsets
    std::vector<uint64_t> level_offsets;  // byte offset of each level
    uint64_t level_bytes = 0;
    BufferRange level(int i) const { return BufferRange(levels, level_offsets[i], level_bytes); }
  };
  void prepare(int width, int height);
  void record(int width, int height);

  Context& context_;
  SiftOptions options_;
  uint32_t capacity_;
  std::vector<double> level_sigmas_;  // blur from level i-1 to level i (OpenCV's sig[i])
  double base_sigma_ = 0;             // blur of the (doubled) input to reach sigma
  std::shared_ptr<const Kernel> init_, blur_, downsample_, extrema_, orientation_, descriptor_;
  std::shared_ptr<const Kernel> args_candidates_, args_oriented_;
  Sequence sequence_;
  int prepared_width_ = 0, prepared_height_ = 0;
  std::vector<Octave> octaves_;
  Buffer input_, staging_, tmp_, candidates_, oriented_, descriptors_, control_;
  uint32_t dropped_ = 0;
};

}  // namespace jaguar
