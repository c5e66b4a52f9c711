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
  ~VulkanSift() override;

  Features extract(const cv::Mat& image) override;
  std::string name() const override { return "vulkan-sift"; }
  const SiftOptions& options() const override { return options_; }
  /// Keypoints the last extract() lost to the capacity (0 normally).
  uint32_t lastDropped() const { return dropped_; }
  /// Frame sizes that between them take every kernel extract() can use for frames of at most
  /// `max_pixels` (16 .. 4096 a side): each kernel's compiled form is size-free, but which
  /// kernels a frame takes depends on its size (narrow rows, short columns, small later
  /// octaves, the polyphase row passes' chunks).
  std::vector<cv::Size> warmUpSizes(int64_t max_pixels) const;
  /// Extracts features of a generated texture at each of warmUpSizes(max_pixels), so that every
  /// kernel is made and has run once (CPU drivers compile at the first dispatch). Extractors
  /// warming up at once on one context may share the work: this one takes the sizes whose
  /// index is `part` modulo `parts`. `progress` (optional) hears each size done.
  void warmUp(int64_t max_pixels, int part = 0, int parts = 1,
              const std::function<void(int done, int total)>& progress = {});
  /// Pretend the device binds at most `bytes` per texel buffer when choosing how the stages
  /// after the pyramid bind the levels: all octaves' in one binding (one dispatch per stage),
  /// an octave's in one (a dispatch per octave), or one level per binding. The results are
  /// the same; tests exercise the other paths with it.
  void limitBindingRange(uint64_t bytes) {
    binding_limit_ = bytes;
    prepared_width_ = prepared_height_ = 0;  // the levels' layout depends on it (prepare() records anew)
  }
  /// Make the first octave's polyphase row passes at most `levels` levels a dispatch (the
  /// default: up to six, as many rows images as 48 MiB holds; the largest inputs take one). The
  /// results are the same; tests exercise the chunked path with it.
  void limitRowsImages(size_t levels) {
    rows_images_limit_ = std::max<size_t>(1, levels);
    prepared_width_ = prepared_height_ = 0;  // tmp_ holds the rows images (prepare() sizes it)
  }
  /// Descriptor histograms with paired bins (two floats per 64-bit word: half the scattered
  /// updates per sample, which run lane by lane on CPU drivers; needs shaderInt64) or plain
  /// float bins. The default: paired on CPU devices that have shaderInt64, plain elsewhere.
  /// The two differ only in summation order. Throws std::invalid_argument for paired bins
  /// without shaderInt64.
  void usePairedBins(bool paired);
  /// Whether the last, small octaves (at most 4,096 pixels each) are built in one
  /// dispatch (sift/small_octaves.comp) instead of ten or more each: the default on CPU devices,
  /// where a dispatch costs more than such an octave's work. The results are the same.
  void fuseSmallOctaves(bool fuse);
  /// The pyramid's blurs store 64-bit words (DeviceBlur::useStore64): the default on CPU
  /// devices with shaderInt64. The results are the same.
  void useStore64(bool store64) {
    blur_.useStore64(store64);
    recorded_ = false;
  }
  /// The pyramid's blurs read 8 pixels per fetch (DeviceBlur::useOctets): the default on CPU
  /// devices.
  void useOctets(bool octets) {
    blur_.useOctets(octets);
    recorded_ = false;
  }
  /// The pyramid's blurs compute this many outputs per invocation (DeviceBlur::useOutputs):
  /// 16 on CPU devices, 4 on GPUs. The results are the same.
  void useBlurOutputs(uint32_t outputs) {
    blur_.useOutputs(outputs);
    recorded_ = false;
  }
  /// With upsampling, the doubled base image by two kernels that resize and blur together
  /// (sift/upsample_rows.comp, upsample_columns.comp: half the rows of the row pass, and no
  /// pass writing the doubled image), the default on CPU devices; else resized
  /// (sift/init.comp), then blurred.
  /// The two round at other points, so their levels differ by about a unit of 1/256. Ignored
  /// without shaderInt64 (the kernels store 64-bit words) or where the base blur's radius
  /// exceeds 26 (sigma over about 6.4); throws std::invalid_argument without upsampling.
  void usePolyphaseBase(bool polyphase);
  /// With the polyphase base, the first octave's other levels the same way: each from the
  /// input directly, blurred by its total sigma (the base blur and the steps to it, composed),
  /// where OpenCV blurs each level into the next. Gaussians compose, so the levels are the
  /// same but for rounding (once per level here, at every step there) and the kernels' cut
  /// tails. A level's rows are blurred at the input's height, and the interior taps fold the
  /// resize in (RADIUS + 2 a phase): on lavapipe at 400x533 the first octave takes about 0.8
  /// of the time of blurring each level into the next, though the radii grow (5 to 20).
  /// The default on CPU devices with upsampling; ignored without the polyphase base, without
  /// shaderInt64, or where the last level's radius exceeds 26.
  void usePolyphaseLevels(bool levels);
  /// The polyphase kernels' line ends (the rows before the first column segment that reads no
  /// reflected or clamped row, and after the last; the same for each row's pixels) by a kernel
  /// that reads each source row or pixel once and interpolates and reflects at compile-time
  /// places (the EDGES variants of upsample_columns.comp and upsample_rows.comp), where the
  /// border segments' kernels reflect, read and interpolate per window row or pixel: the same
  /// levels, bit for bit. The default; columns shorter than the edge windows and rows narrower
  /// than 64 pixels take the border segments regardless.
  void usePolyphaseEdges(bool edges) {
    polyphase_edges_ = edges;
    recorded_ = false;
  }
  /// Each octave after the first takes its first three levels as every second pixel of the
  /// previous octave's last three, where OpenCV takes the base so and blurs it into the next
  /// two: level L + j of an octave is blurred to 2 sigma 2^(j / L), twice level j's sigma.
  /// The same levels but for rounding (none here) and aliasing (a Gaussian of sigma >= 3.2
  /// passes under 1e-5 of the amplitude at the half-size grid's Nyquist frequency): two blurs
  /// fewer per octave. The default; else the octave's base alone, as OpenCV.
  void useDownsampledLevels(bool downsampled);
  /// With the first octave's polyphase levels and the downsampled levels, the first octave's
  /// last three levels' column kernels also write the second octave's first three (every
  /// second pixel of every second row, upsample_columns' HALF) where sift/downsample.comp copied
  /// them after: bit for bit the same, a dispatch and a pass over three levels fewer. The default.
  void fuseFirstDownsample(bool fuse) {
    fuse_first_downsample_ = fuse;
    recorded_ = false;
  }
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
    return std::min<uint64_t>(uint64_t(context_.device().max_texel_buffer_elements) * 4, binding_limit_);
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
  bool polyphase_edges_ = true;
  bool fuse_first_downsample_ = true;
  size_t first_small_ = 0;  // the first fused octave (octaves_.size(): none)
  Buffer input_, staging_, tmp_, seen_, detected_, refined_, oriented_, selected_, descriptors_, control_;
  Buffer polyphase_weights_;  // the rows kernels' level_weights: 64 floats a level (makePolyphaseLevels)
  size_t rows_images_ = 1;    // polyphase row passes tmp_ holds at once (prepare())
  size_t rows_images_limit_ = ~size_t(0);  // limitRowsImages
  uint32_t dropped_ = 0;
  uint64_t binding_limit_ = ~0ull;
};

}  // namespace jaguar
