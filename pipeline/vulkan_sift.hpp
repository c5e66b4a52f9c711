// SIFT on the Vulkan device: the whole of Lowe's pipeline as compute kernels in one
// submission, with keypoint counts kept on the device until the end (shaders/sift/).
#pragma once

#include <algorithm>
#include <array>
#include <functional>
#include <map>
#include <memory>
#include <vector>

#include "pipeline/features.hpp"
#include "pipeline/gaussian_blur.hpp"
#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

/// How VulkanSift lays its work out on a device. Every shape gives the same keypoints and
/// descriptors, bit for bit, except where a field says otherwise; forDevice() picks the
/// fastest for a kind of device, and tests run the others (CI has no GPU: the GPUs' shape runs
/// on lavapipe too).
struct SiftShape {
  /// Outputs per invocation of the pyramid's blurs (DeviceBlur::useOutputs): 4, 8 or 16.
  uint32_t blur_outputs = 16;
  /// The blurs read 8 pixels per fetch (16-byte texels), where blur_outputs is a multiple of 8.
  bool octets = true;
  /// The blurs store 64-bit words (half the store components CPU drivers store one by one).
  /// Needs shaderInt64.
  bool store64 = true;
  /// Descriptor histograms with paired bins (two floats per 64-bit word: half the scattered
  /// updates per sample); plain float bins otherwise, which differ only in summation order.
  /// Needs shaderInt64.
  bool paired_bins = true;
  /// The last, small octaves (at most 4,096 pixels each) in one dispatch (sift/small_octaves.comp)
  /// instead of ten or more each.
  bool fuse_small_octaves = true;
  /// With upsampling, the doubled base image by two kernels that resize and blur together
  /// (sift/upsample_rows.comp, upsample_columns.comp), where it is resized, then blurred: the
  /// two round at other points, so their levels differ by about a unit of 1/256. Needs
  /// upsampling and shaderInt64; sigmas whose base blur's radius exceeds 26 take the other.
  bool polyphase_base = true;
  /// With the polyphase base, the first octave's other levels each from the input directly,
  /// blurred by its total sigma, where OpenCV blurs each level into the next: the same levels
  /// but for rounding and the kernels' cut tails.
  bool polyphase_levels = true;
  /// The polyphase kernels' line ends by kernels that read each source row or pixel once
  /// (their EDGES variants), where the border segments' kernels reflect per window pixel.
  bool polyphase_edges = true;
  /// Each octave after the first takes its first three levels as every second pixel of the
  /// previous octave's last three, where OpenCV takes the base so and blurs it into the next
  /// two: the same levels but for rounding (none here) and aliasing (a Gaussian of sigma >=
  /// 3.2 passes under 1e-5 at the half-size grid's Nyquist frequency).
  bool downsampled_levels = true;
  /// With the polyphase levels and downsampled levels, the first octave's last three levels'
  /// column kernels also write the second octave's first three.
  bool fuse_first_downsample = true;
  /// Tests: pretend the device binds at most this many bytes per texel buffer, so that the
  /// stages after the pyramid take the per-octave or per-level bindings.
  uint64_t binding_limit = ~0ull;
  /// Tests: the first octave's polyphase row passes at most this many levels a dispatch.
  size_t rows_images_limit = ~size_t(0);

  /// The fastest known shape: CPU devices take every fusion above; GPUs 4 blur outputs per
  /// invocation, quads, 32-bit stores, plain bins and the per-level kernels (the fused and
  /// polyphase kernels' windows are sized for CPU lanes, and no GPU has run them yet).
  static SiftShape forDevice(const DeviceInfo& device, const SiftOptions& options);
  /// Throws std::invalid_argument naming a field the device or the options cannot take.
  void check(const DeviceInfo& device, const SiftOptions& options) const;
};

/// OpenCV's SIFT, step for step, on the device. Gaussian levels are kept in 16-bit fixed point
/// (value x 256), which moves a few near-threshold extrema (97-99% of OpenCV's keypoints are
/// the same); descriptors are interchangeable with OpenCvSift's. Limits: octave_layers <= 3,
/// each blur step within radius 27 (std::invalid_argument otherwise: one layer at sigma 1.6);
/// every Gaussian level must fit the device's maxStorageBufferRange and maxTexelBufferElements
/// (lavapipe, 128 MiB: 4096x4096 with upsampling). One extract() at a time: not thread-safe.
class VulkanSift : public FeatureExtractor {
 public:
  /// `capacity`: entries of each device list (detections, refined extrema, oriented
  /// keypoints); more are counted and dropped (lastDropped() says how many).
  explicit VulkanSift(Context& context, const SiftOptions& options = {}, uint32_t capacity = 32768);
  /// With another shape than the device's (tests, benchmarks).
  VulkanSift(Context& context, const SiftOptions& options, const SiftShape& shape, uint32_t capacity = 32768);
  ~VulkanSift() override;

  Features extract(const cv::Mat& image) override;
  std::string name() const override { return "vulkan-sift"; }
  const SiftOptions& options() const override { return options_; }
  /// Keypoints the last extract() lost to the capacity (0 normally).
  uint32_t lastDropped() const { return dropped_; }
  /// Frame sizes that between them take every kernel extract() can use for frames of at most
  /// `max_pixels` and `min_side` .. 4096 pixels a side: each kernel's compiled form is
  /// size-free, but which kernels a frame takes depends on its size (narrow rows, short
  /// columns, small later octaves, the polyphase row passes' chunks).
  std::vector<cv::Size> warmUpSizes(int64_t max_pixels, int min_side = 16) const;
  /// Extracts features of a generated texture at each of warmUpSizes(max_pixels), so that every
  /// kernel is made and has run once (CPU drivers compile at the first dispatch). Extractors
  /// warming up at once on one context may share the work: this one takes the sizes whose
  /// index is `part` modulo `parts`. `progress` (optional) hears each size done.
  void warmUp(int64_t max_pixels, int min_side = 16, int part = 0, int parts = 1,
              const std::function<void(int done, int total)>& progress = {});
  const SiftShape& shape() const { return shape_; }
  /// Times every dispatch (Sequence::timeEachDispatch; the marks serialise dispatches on
  /// drivers that overlap them): lastDispatchTimes() holds the last extract()'s, in order.
  void timeEachDispatch(bool on) {
    sequence_.timeEachDispatch(on);
    recorded_ = false;
  }
  const std::vector<StageTime>& lastDispatchTimes() const { return sequence_.dispatchTimes(); }
  /// Weights the polyphase kernels' push constants carry: radius + 3 taps for even radii, so
  /// kMaxPolyphaseRadius 26.
  static constexpr int kPolyphaseWeights = 29;

 private:
  // The shape's parts, each with what it needs made (kernels, weights) and what it changes
  // reset (the recording, or the prepared size's buffers).
  void usePairedBins(bool paired);
  void fuseSmallOctaves(bool fuse);
  void usePolyphaseBase(bool polyphase);
  void usePolyphaseLevels(bool levels);
  void useDownsampledLevels(bool downsampled);
  struct Octave {
    int width = 0, height = 0, pitch = 0;  // pitch: pixels per row, a multiple of 8 (DeviceBlur::pitchFor)
    // octave_layers + 3 Gaussian levels (16-bit fixed point), level_stride apart, from byte
    // `base` of `levels`: the octave's own buffer, or the one all fused small octaves share.
    const Buffer* levels = nullptr;
    uint64_t base = 0, level_bytes = 0, level_stride = 0;
    // The octave's bits in `seen_` (one per layer and pixel: a refined extremum's final
    // position), from this word on.
    uint32_t seen_word = 0;
    uint64_t seenWords(int layers) const { return (uint64_t(layers) * pitch * height + 31) / 32; }
    BufferRange level(int i) const { return BufferRange(*levels, base + i * level_stride, level_bytes); }
  };
  void prepare(int width, int height);
  /// First-octave levels whose polyphase row passes one dispatch takes (tmp_ holds their
  /// images): a divisor of the level count, so that the chunks are few and known.
  size_t rowsChunk(int width, int height) const;
  /// Bytes one texel binding may span (device limit or limitBindingRange).
  uint64_t rangeLimit() const {
    return std::min<uint64_t>(uint64_t(context_.device().max_texel_buffer_elements) * 4,
                              shape_.binding_limit);
  }
  void record(int width, int height);
  /// The next octave's first copied_levels_ levels from `prev`'s (sift/downsample.comp).
  void recordDownsample(const Octave& prev, const Octave& oct);
  /// A first-octave level's kernels (sift/upsample_rows.comp, upsample_columns.comp) for its
  /// total blur of the doubled input, and their weights.
  struct PolyphaseLevel {
    int radius = 0;
    // The interior variants' polyphase taps, the border variants' blur weights w[0 .. radius].
    std::array<float, kPolyphaseWeights> interior_weights{};  // polyphaseSumDifferenceTaps
    std::array<float, kMaxBlurRadius + 1> border_weights{};
    // Made on first use: [columns, columns with HALF][variant: interior, border segments,
    // EDGES] (recordPolyphaseColumns; the rows' kernels, which serve several levels, from the
    // context's cache).
    std::shared_ptr<const Kernel> kernels[2][3];
  };
  /// The weights of the first `count` polyphase levels, made where missing (their kernels are
  /// made on first use); false where they cannot serve (no upsampling, no shaderInt64, or a
  /// radius past kMaxPolyphaseRadius).
  bool makePolyphaseLevels(size_t count);
  /// The row passes of first-octave levels first .. first + count - 1 (count <= rows_images_)
  /// from the doubled input in the polyphase kernels (usePolyphaseBase), into their images of
  /// tmp_: both kinds of segments of all the levels in one dispatch each where EDGES serves,
  /// the segments split by `split_radius` (the largest of all the levels).
  void recordPolyphaseRows(BufferRange input, int width, int height, size_t first, size_t count,
                           int split_radius);
  /// A first-octave level's column pass from its rows image, into `out`; with `half`, its every
  /// second pixel of every second row there too (the next octave's).
  void recordPolyphaseColumns(BufferRange rows, int height, PolyphaseLevel& level, BufferRange out,
                              const BufferRange* half);

  Context& context_;
  SiftOptions options_;
  SiftShape shape_;
  uint32_t capacity_;
  std::vector<double> level_sigmas_;  // blur from level i-1 to level i (OpenCV's sig[i])
  double base_sigma_ = 0;             // blur of the (doubled) input to reach sigma
  std::vector<double> total_sigmas_;  // level i's total blur of the (doubled) input
  DeviceBlur blur_;
  std::shared_ptr<const Kernel> init_, downsample_, select_, small_octaves_;
  std::vector<PolyphaseLevel> polyphase_levels_;  // level 0's, then (usePolyphaseLevels) the others'
  bool polyphase_ = false, polyphase_all_levels_ = false;
  // [1]: the octave's levels in one binding; made on first use.
  std::shared_ptr<const Kernel> detect_[2];
  std::shared_ptr<const Kernel> refine_[2], orientation_[2], descriptor_[2];
  std::shared_ptr<const Kernel> args_[2];  // per list: detected, refined (sift/select.comp does the others')
  Sequence sequence_;
  int prepared_width_ = 0, prepared_height_ = 0;
  // sequence_ holds the commands for the prepared size and the current settings: extract()
  // submits them again rather than recording them anew (about 0.5 ms of host time on
  // lavapipe at 400x533). Cleared by prepare() and by every setting.
  bool recorded_ = false;
  std::vector<Octave> octaves_;
  // The levels: every octave's in shared_levels_ where they fit one binding (one_binding_),
  // else each octave's before the fused small ones in octave_levels_, the others (and their
  // scratch image) in shared_levels_.
  bool one_binding_ = false;
  std::vector<Buffer> octave_levels_;
  Buffer shared_levels_, blur_weights_;  // the latter: the fused octaves' blur weights
  Buffer octave_table_;                  // the kernels' octave sizes and places (sift/octaves.glsl)
  bool fuse_small_ = false;
  int copied_levels_ = 3;  // useDownsampledLevels

  size_t first_small_ = 0;  // the first fused octave (octaves_.size(): none)
  Buffer input_, staging_, tmp_, seen_, detected_, refined_, oriented_, selected_, descriptors_, control_;
  Buffer polyphase_weights_;  // the rows kernels' level_weights: 64 floats a level (makePolyphaseLevels)
  size_t rows_images_ = 1;    // polyphase row passes tmp_ holds at once (prepare())
  uint32_t dropped_ = 0;
};

}  // namespace jaguar
