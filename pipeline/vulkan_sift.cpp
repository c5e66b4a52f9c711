#include "pipeline/vulkan_sift.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <jaguar/shaders.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

#include "pipeline/gaussian_blur.hpp"
#include "pipeline/vulkan_sift_polyphase.hpp"
#include "runtime/error.hpp"

namespace jaguar {

using namespace sift_polyphase;

namespace {

constexpr int kMaxOctaves = 16;  // SIFT_MAX_OCTAVES in shaders/sift/control.glsl
constexpr uint32_t kKeypointWorkgroup = 64;

// Mirrors SiftKeypoint in shaders/sift/sift_common.glsl.
struct DeviceKeypoint {
  float x, y, size, response, angle;
  int32_t octave, level_octave, layer;
  float ox, oy;
  int32_t ix, iy;
  float scale, pad0, pad1, pad2;
};
static_assert(sizeof(DeviceKeypoint) == 64);

// Mirrors SiftList and SiftControl in shaders/sift/control.glsl.
struct List {
  uint32_t total, pad[3];
  uint32_t count[kMaxOctaves], start[kMaxOctaves], args[kMaxOctaves * 3];
};
enum ListId { kDetected = 0, kRefined = 1, kOriented = 2, kSelected = 3 };
struct Control {
  List lists[4];
};
uint64_t argsOffset(ListId list, uint32_t octave) {
  return offsetof(Control, lists) + sizeof(List) * list + offsetof(List, args) + octave * 12;
}

constexpr uint32_t kDetectPixels = 8;  // pixels per invocation of detect.comp (PIXELS, written out there)

// Fused small octaves (sift/small_octaves.comp): at most this many pixels each, at most this
// many of them (MAX_OCTAVES there), one workgroup of one subgroup (its barriers then cost
// nothing on CPU drivers: 0.51 ms at 400x533 on lavapipe where 64 invocations took 0.88).
constexpr uint64_t kSmallOctavePixels = 4096;
constexpr size_t kMaxSmallOctaves = 6;
struct SmallOctavesPush {
  int32_t src_pitch, count, tmp, src_stride;  // src_stride: quads from level to level
  int32_t octaves[kMaxSmallOctaves][4];       // width, height, first quad, quads per level
};
static_assert(sizeof(SmallOctavesPush) <= 128);

// Row o of the octave table (shaders/sift/octaves.glsl): two uvec4 texels.
struct OctaveRow {
  uint32_t width, height, pitch, pad0;
  uint32_t level_base, level_texels, seen_word, pad1;  // in 4-byte texels
};
struct DetectPush {
  int32_t width, height, pitch, octave, segment;
  float threshold;
  uint32_t capacity, level_texels;
};
// The later stages: `segment` of the lists, `base0` where their level binding starts.
struct RefinePush {
  int32_t segment, first_octave;
  float contrast_threshold, edge_threshold, sigma;
  uint32_t capacity, base0;
};
struct KeypointPush {
  int32_t segment;
  uint32_t capacity, base0;
};
// sift/init.comp: the input's size, the base image's pitch, the input's.
struct InitPush {
  int32_t width, height, pitch, input_pitch;
};
// sift/downsample.comp: the previous octave's pitch, this one's size and pitch, both level
// strides (in 8-pixel units) and how many levels one dispatch copies.
struct DownsamplePush {
  int32_t src_pitch, width, height, pitch, src_stride, dst_stride, levels;
};
struct ArgsPush {
  uint32_t octaves, capacity;
};
struct SelectPush {
  uint32_t octaves, capacity, max_features;
};

uint64_t alignUp(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

// Rows padded to 16 bytes, so that upsample_rows reads 16 source pixels a texel.
uint64_t inputPitch(int width) { return alignUp(uint64_t(width), 16); }

Groups imageGroups(int w, int h) {
  return {(static_cast<uint32_t>(w) + 15) / 16, (static_cast<uint32_t>(h) + 15) / 16, 1};
}

// OpenCV's KeyPoint_LessThan (used by removeDuplicatedSorted).
bool keypointLess(const Keypoint& a, const Keypoint& b) {
  if (a.x != b.x) return a.x < b.x;
  if (a.y != b.y) return a.y < b.y;
  if (a.size != b.size) return a.size > b.size;
  if (a.angle != b.angle) return a.angle < b.angle;
  if (a.response != b.response) return a.response > b.response;
  return a.octave > b.octave;
}

}  // namespace

SiftShape SiftShape::forDevice(const DeviceInfo& device, const SiftOptions& options) {
  SiftShape s;
  const bool cpu = device.isCpu();
  s.blur_outputs = cpu ? 16 : 4;
  s.octets = cpu;
  s.store64 = cpu && device.shader_int64;
  s.paired_bins = cpu && device.shader_int64;
  s.fuse_small_octaves = cpu;
  s.polyphase_base = s.polyphase_levels = cpu && options.upsample && device.shader_int64;
  return s;
}

void SiftShape::check(const DeviceInfo& device, const SiftOptions& options) const {
  auto fail = [](const std::string& why) { throw std::invalid_argument("SiftShape: " + why); };
  if (blur_outputs != 4 && blur_outputs != 8 && blur_outputs != 16) fail("blur_outputs must be 4, 8 or 16");
  if (octets && blur_outputs % 8) fail("octets need blur_outputs a multiple of 8");
  if ((store64 || paired_bins || polyphase_base) && !device.shader_int64)
    fail("store64, paired_bins and polyphase_base need shaderInt64, which " + device.name + " lacks");
  if (polyphase_base && !options.upsample)
    fail("polyphase_base is for upsampled inputs (SiftOptions::upsample)");
  if (polyphase_levels && !polyphase_base) fail("polyphase_levels needs polyphase_base");
  if (rows_images_limit == 0) fail("rows_images_limit must be positive");
}

VulkanSift::VulkanSift(Context& context, const SiftOptions& options, uint32_t capacity)
    : VulkanSift(context, options, SiftShape::forDevice(context.device(), options), capacity) {}

VulkanSift::VulkanSift(Context& context, const SiftOptions& options, const SiftShape& shape,
                       uint32_t capacity)
    : context_(context),
      options_(options),
      shape_(shape),
      capacity_(capacity),
      blur_(context, BlurStorage::Fixed16),
      sequence_(context, 16) {
  options.check();
  shape.check(context.device(), options);
  if (options.octave_layers > 3)
    throw std::invalid_argument("VulkanSift supports octave_layers up to 3 (got " +
                                std::to_string(options.octave_layers) + ")");
  if (capacity == 0) throw std::invalid_argument("VulkanSift capacity must be positive");

  // The blurs between levels, as OpenCV's buildGaussianPyramid computes them.
  const int L = options.octave_layers;
  level_sigmas_.assign(L + 3, 0.0);
  level_sigmas_[0] = options.sigma;
  const double k = std::pow(2.0, 1.0 / L);
  for (int i = 1; i < L + 3; ++i) {
    const double prev = std::pow(k, i - 1) * options.sigma, total = prev * k;
    level_sigmas_[i] = std::sqrt(total * total - prev * prev);
  }
  // createInitialImage: float arithmetic, as there.
  const float s = static_cast<float>(options.sigma), init = static_cast<float>(options.input_blur);
  base_sigma_ = std::sqrt(std::max(s * s - init * init * (options.upsample ? 4.0f : 1.0f), 0.01f));
  // Level i's total blur of the (doubled) input: the base blur and every step up to it, in
  // quadrature (Gaussians compose so).
  total_sigmas_.assign(L + 3, base_sigma_);
  double sum2 = base_sigma_ * base_sigma_;
  for (int i = 1; i < L + 3; ++i) {
    sum2 += level_sigmas_[i] * level_sigmas_[i];
    total_sigmas_[i] = std::sqrt(sum2);
  }
  for (double sigma : level_sigmas_) gaussianRadius(sigma);
  auto decimal = [](double v) {
    std::ostringstream s;
    s << std::setprecision(3) << v;
    return s.str();
  };
  if (gaussianRadius(level_sigmas_.back()) > kMaxBlurRadius)
    throw std::invalid_argument(
        "SIFT sigma too large for the device blur: the step to the last level (sigma " +
        decimal(level_sigmas_.back()) + ", from sigma " + decimal(options.sigma) + " and " +
        std::to_string(L) + " octave layers) needs a blur radius of " +
        std::to_string(gaussianRadius(level_sigmas_.back())) + ", over " + std::to_string(kMaxBlurRadius) +
        "; use more layers or a smaller sigma");

  const std::array<uint32_t, 3> image_wg{16, 16, 1}, list_wg{kKeypointWorkgroup, 1, 1};
  const uint32_t layers = static_cast<uint32_t>(L);
  init_ = context.kernel({"sift_init",
                          shaders::sift_init,
                          {Access::Texels, Access::Write},
                          sizeof(InitPush),
                          image_wg,
                          {options.upsample ? 1u : 0u}});
  blur_.useOutputs(shape.blur_outputs);
  blur_.useOctets(shape.octets);
  blur_.useStore64(shape.store64);
  usePolyphaseBase(shape.polyphase_base);
  usePolyphaseLevels(shape.polyphase_levels);
  downsample_ = context.kernel({"sift_downsample",
                                shaders::sift_downsample,
                                {Access::Texels4, Access::Write},
                                sizeof(DownsamplePush),
                                image_wg,
                                {}});
  useDownsampledLevels(shape.downsampled_levels);
  fuseSmallOctaves(shape.fuse_small_octaves);
  // Two variants each: the Gaussian levels a kernel reads in one binding (the fast path: a
  // level chosen per lane is an offset, not a choice among bindings) or one binding per level,
  // for octaves whose levels exceed maxTexelBufferElements together. Every kernel after the
  // pyramid binds all L + 3 levels first (sift/levels.glsl); detection reads runs of eight
  // pixels, so as 16-byte texels.
  const Access T = Access::Texels, T4 = Access::Texels4;
  for (uint32_t one_range : {0u, 1u}) {
    refine_[one_range] = context.kernel(
        {"sift_refine",
         shaders::sift_refine,
         {T, T, T, T, T, T, Access::Read, Access::Write, Access::ReadWrite, Access::ReadWrite, T4},
         sizeof(RefinePush),
         list_wg,
         {layers, one_range}});
    orientation_[one_range] =
        context.kernel({"sift_orientation",
                        shaders::sift_orientation,
                        {T, T, T, T, T, T, Access::Read, Access::Write, Access::ReadWrite, T4},
                        sizeof(KeypointPush),
                        list_wg,
                        {one_range}});
  }
  const DeviceInfo& dev = context.device();
  usePairedBins(shape.paired_bins);
  select_ = context.kernel({"sift_select",
                            shaders::sift_select,
                            {Access::Read, Access::Write, Access::ReadWrite},
                            sizeof(SelectPush),
                            // One subgroup on CPU devices: 0.23-0.25 ms where 256 invocations took 0.27-0.28.
                            {dev.isCpu() ? std::max(1u, dev.subgroup_size) : 256u, 1, 1},
                            {}});
  // Refinement and orientation run one invocation per item; sift/select.comp does this work
  // for the oriented and selected lists.
  for (uint32_t list : {kDetected, kRefined})
    args_[list] = context.kernel({"sift_dispatch_args",
                                  shaders::sift_dispatch_args,
                                  {Access::ReadWrite},
                                  sizeof(ArgsPush),
                                  {1, 1, 1},
                                  {list, kKeypointWorkgroup}});

  detected_ = Buffer(context, uint64_t(capacity) * sizeof(uint32_t), MemoryUsage::Device, "sift detections");
  refined_ =
      Buffer(context, uint64_t(capacity) * sizeof(DeviceKeypoint), MemoryUsage::Device, "sift extrema");
  oriented_ =
      Buffer(context, uint64_t(capacity) * sizeof(DeviceKeypoint), MemoryUsage::Device, "sift keypoints");
  selected_ =
      Buffer(context, uint64_t(capacity) * sizeof(DeviceKeypoint), MemoryUsage::Device, "sift selected");
  descriptors_ =
      Buffer(context, uint64_t(capacity) * 128 * sizeof(float), MemoryUsage::Device, "sift descriptors");
  control_ = Buffer(context, sizeof(Control), MemoryUsage::Device, "sift control");
}

VulkanSift::~VulkanSift() = default;

void VulkanSift::usePolyphaseBase(bool polyphase) {
  polyphase_ = polyphase && makePolyphaseLevels(1);
  prepared_width_ = prepared_height_ = 0;  // prepare() sizes the rows images anew
}

void VulkanSift::usePolyphaseLevels(bool levels) {
  polyphase_all_levels_ = levels && makePolyphaseLevels(total_sigmas_.size());
  prepared_width_ = prepared_height_ = 0;  // the rows images' chunks depend on it (prepare())
}

void VulkanSift::fuseSmallOctaves(bool fuse) {
  fuse_small_ = fuse;
  prepared_width_ = prepared_height_ = 0;  // the octaves' buffers change (prepare() records anew)
  // The kernel copies copied_levels_ levels (its last specialization constant).
  if (!fuse || (small_octaves_ && small_octaves_->desc().constants.back() == uint32_t(copied_levels_)))
    return;
  // Made on first use only: GPUs take the per-level kernels.
  const int L = options_.octave_layers;
  const uint32_t layers = static_cast<uint32_t>(L);
  // The small octaves' blurs all take the largest radius, the weights past a level's own
  // radius zero: the same sums as the per-level kernels (x + 0 * y == x).
  int max_radius = 0;
  for (int i = 1; i < L + 3; ++i) max_radius = std::max(max_radius, gaussianRadius(level_sigmas_[i]));
  std::vector<float> weights(size_t(L + 2) * (max_radius + 1), 0.0f);
  for (int i = 1; i < L + 3; ++i) {
    const std::vector<float> w = deviceBlurWeights(level_sigmas_[i]);
    std::copy(w.begin(), w.end(), weights.begin() + (i - 1) * (max_radius + 1));
  }
  blur_weights_ =
      Buffer(context_, weights.size() * sizeof(float), MemoryUsage::Device, "sift small-octave weights");
  upload(context_, blur_weights_, weights.data(), weights.size() * sizeof(float));
  small_octaves_ = context_.kernel(
      {"sift_small_octaves",
       shaders::sift_small_octaves,
       {Access::Read, Access::ReadWrite, Access::Read},
       sizeof(SmallOctavesPush),
       {std::max(1u, context_.device().subgroup_size), 1, 1},
       {static_cast<uint32_t>(max_radius), layers + 2, layers, static_cast<uint32_t>(copied_levels_)}});
}

void VulkanSift::useDownsampledLevels(bool downsampled) {
  copied_levels_ = downsampled ? 3 : 1;
  recorded_ = false;
  fuseSmallOctaves(fuse_small_);  // its kernel copies as many
}

void VulkanSift::usePairedBins(bool paired) {
  for (uint32_t one_range : {0u, 1u})
    descriptor_[one_range] =
        context_.kernel({paired ? "sift_descriptor_paired" : "sift_descriptor",
                         paired ? shaders::sift_descriptor_paired : shaders::sift_descriptor,
                         {Access::Texels, Access::Texels, Access::Texels, Access::Texels, Access::Texels,
                          Access::Texels, Access::Read, Access::Write, Access::Read, Access::Texels4},
                         sizeof(KeypointPush),
                         {std::max(1u, context_.device().subgroup_size), 1, 1},  // one subgroup per keypoint
                         {one_range}});
  recorded_ = false;
}

void VulkanSift::prepare(int width, int height) {
  if (width == prepared_width_ && height == prepared_height_) return;
  recorded_ = false;
  const DeviceInfo& dev = context_.device();
  const int base_w = options_.upsample ? width * 2 : width, base_h = options_.upsample ? height * 2 : height;
  const int first_octave = options_.upsample ? -1 : 0;
  const int n_octaves = std::min(
      kMaxOctaves, static_cast<int>(std::lrint(
                       std::log(static_cast<double>(std::min(base_w, base_h))) / std::log(2.0) - 2)) -
                       first_octave);
  const int L = options_.octave_layers;
  const uint64_t align = std::max<uint64_t>(256, dev.min_storage_buffer_offset_alignment);
  const uint64_t base_bytes = blur_.imageBytes(DeviceBlur::pitchFor(base_w), base_h);
  if (base_bytes > dev.max_storage_buffer_range)
    throw DeviceLimitError(
        "a " + std::to_string(width) + "x" + std::to_string(height) + " image needs pyramid levels of " +
        std::to_string(base_bytes >> 20) + " MiB, over the device's maxStorageBufferRange of " +
        std::to_string(dev.max_storage_buffer_range >> 20) + " MiB; downscale it or turn off upsampling");
  // The kernels read the levels as texel buffers of 4-byte texels.
  if (base_bytes / 4 > dev.max_texel_buffer_elements)
    throw DeviceLimitError("a " + std::to_string(width) + "x" + std::to_string(height) + " image needs " +
                           std::to_string(base_bytes / 4) + " texels per pyramid level, over the device's " +
                           "maxTexelBufferElements of " + std::to_string(dev.max_texel_buffer_elements) +
                           "; downscale it or turn off upsampling");
  // Buffers are kept and reused while big enough: an index build feeds images of every size,
  // and fresh device memory costs an allocation and first-touch page faults each time.
  auto reuse = [&](Buffer&& old, uint64_t bytes, MemoryUsage usage, const std::string& name) {
    return old && old.size() >= bytes ? std::move(old) : Buffer(context_, bytes, usage, name);
  };
  // The last octaves, while small enough, are fused into one dispatch (never octave 0: the
  // base image and its blur come first) and share one buffer, their scratch image after them.
  std::vector<std::pair<int, int>> sizes;
  for (int o = 0, w = base_w, h = base_h; o < n_octaves; ++o, w = std::max(1, w / 2), h = std::max(1, h / 2))
    sizes.emplace_back(w, h);
  size_t first_small = sizes.size();
  while (fuse_small_ && first_small > 1 && sizes.size() - first_small < kMaxSmallOctaves &&
         uint64_t(sizes[first_small - 1].first) * sizes[first_small - 1].second <= kSmallOctavePixels)
    --first_small;
  octaves_.clear();
  uint64_t all_bytes = 0, seen_words = 0;  // every octave's levels, one after the other
  for (int o = 0; o < n_octaves; ++o) {
    Octave oct;
    oct.width = sizes[o].first;
    oct.height = sizes[o].second;
    oct.pitch = DeviceBlur::pitchFor(oct.width);
    oct.seen_word = static_cast<uint32_t>(seen_words);
    seen_words += oct.seenWords(L);
    oct.level_bytes = blur_.imageBytes(oct.pitch, oct.height);
    oct.level_stride = alignUp(oct.level_bytes, align);
    all_bytes += oct.level_stride * (L + 3);
    octaves_.push_back(oct);
  }
  // Where every octave's levels fit one texel binding (14 MB at 400x533), they share one
  // buffer, and each stage after the pyramid is one dispatch for all octaves: on CPU drivers
  // a dispatch costs tens of microseconds, and the small octaves' dispatches were mostly that.
  // Else each octave before the fused small ones has a buffer (and dispatches) of its own.
  one_binding_ = all_bytes <= rangeLimit();
  std::vector<Buffer> old = std::move(octave_levels_);
  old.resize(std::max<size_t>(old.size(), size_t(n_octaves)));
  octave_levels_.clear();
  octave_levels_.resize(n_octaves);
  uint64_t shared_bytes = 0;  // of shared_levels_
  for (size_t o = 0; o < octaves_.size(); ++o) {
    Octave& oct = octaves_[o];
    if (one_binding_ || o >= first_small) {
      oct.base = shared_bytes;
      shared_bytes += oct.level_stride * (L + 3);
    } else {
      octave_levels_[o] = reuse(std::move(old[o]), oct.level_stride * (L + 3), MemoryUsage::Device,
                                "sift octave " + std::to_string(o));
      oct.levels = &octave_levels_[o];
    }
  }
  if (first_small < sizes.size())
    shared_bytes += octaves_[first_small].level_stride;  // the fused octaves' scratch image
  if (shared_bytes) {
    shared_levels_ = reuse(std::move(shared_levels_), shared_bytes, MemoryUsage::Device,
                           one_binding_ ? "sift levels" : "sift small octaves");
    for (size_t o = 0; o < octaves_.size(); ++o)
      if (one_binding_ || o >= first_small) octaves_[o].levels = &shared_levels_;
  }
  // The kernels after the pyramid read each octave's size and place from this table.
  std::vector<OctaveRow> table(octaves_.size());
  for (size_t o = 0; o < octaves_.size(); ++o) {
    const Octave& oct = octaves_[o];
    table[o] = {uint32_t(oct.width),    uint32_t(oct.height),           uint32_t(oct.pitch), 0,
                uint32_t(oct.base / 4), uint32_t(oct.level_stride / 4), oct.seen_word,       0};
  }
  octave_table_ = reuse(std::move(octave_table_), table.size() * sizeof(OctaveRow), MemoryUsage::Device,
                        "sift octave table");
  upload(context_, octave_table_, table.data(), table.size() * sizeof(OctaveRow));
  first_small_ = first_small;
  seen_ = reuse(std::move(seen_), seen_words * 4, MemoryUsage::Device, "sift refined positions");
  input_ = reuse(std::move(input_), inputPitch(width) * height, MemoryUsage::Device, "sift input");
  if (!input_.mapped())
    staging_ = reuse(std::move(staging_), input_.size(), MemoryUsage::Upload, "sift input staging");
  const uint64_t rows_image = polyphaseRowsBytes(width, height);
  rows_images_ = rowsChunk(width, height);
  const uint64_t blur_rows = blur_.imageBytes(DeviceBlur::pitchFor(base_w), base_h);
  tmp_ = reuse(std::move(tmp_), std::max<uint64_t>(blur_rows, rows_images_ * rows_image), MemoryUsage::Device,
               "sift blur rows");
  prepared_width_ = width;
  prepared_height_ = height;
}

size_t VulkanSift::rowsChunk(int width, int height) const {
  if (!polyphase_) return 1;
  // The polyphase row passes' images, up to six at once within kMaxRowsScratch and a binding
  // (one for the largest inputs, where tmp_ holds the blurs' rows image anyway).
  const uint64_t rows_scratch =
      std::min<uint64_t>(kMaxRowsScratch, context_.device().max_storage_buffer_range);
  const size_t fit = size_t(std::clamp<uint64_t>(rows_scratch / polyphaseRowsBytes(width, height), 1,
                                                 std::min(kRowsLevels, shape_.rows_images_limit)));
  // A divisor of the level count, so that the chunks (and their kernels) are a few known ones
  // whatever the size: with three layers all six levels, three, two or one at a time.
  const size_t direct = polyphase_all_levels_ ? total_sigmas_.size() : 1;
  size_t chunk = 1;
  for (size_t d = 1; d <= std::min(fit, direct); ++d)
    if (direct % d == 0) chunk = d;
  return chunk;
}

std::vector<cv::Size> VulkanSift::warmUpSizes(int64_t max_pixels, int min_side) const {
  // Which kernels a frame takes depends on its octaves' widths and heights: rows too narrow
  // for the end-segment kernels (and the polyphase rows' EDGES, under 64 pixels), columns
  // too short for the polyphase EDGES (under about 56 rows), later octaves small enough to
  // be fused (and then a second octave that the first one's columns do not write), and, for
  // large frames, the polyphase rows' chunk. Small, thin, ordinary and the largest frames,
  // both ways round, take them all.
  std::vector<cv::Size> sizes = {{16, 16},   {24, 24},   {40, 100},  {100, 40},  {64, 64},
                                 {90, 122},  {40, 600},  {600, 40},  {24, 600},  {600, 24},
                                 {48, 1000}, {1000, 48}, {333, 251}, {480, 640}, {640, 480}};
  const auto fits = [&](cv::Size s) {
    return s.width >= std::max(16, min_side) && s.height >= std::max(16, min_side) && s.width <= 4096 &&
           s.height <= 4096 && int64_t(s.width) * s.height <= max_pixels;
  };
  // The largest frame (16:9), which also leaves the buffers at their largest; then a square
  // frame for each other chunk of the polyphase row passes that smaller frames take.
  const double unit = std::sqrt(double(max_pixels) / (16 * 9));
  std::vector<size_t> chunks;
  const auto add = [&](cv::Size s) {
    const size_t chunk = rowsChunk(s.width, s.height);
    if (!fits(s) || std::find(chunks.begin(), chunks.end(), chunk) != chunks.end()) return;
    chunks.push_back(chunk);
    sizes.push_back(s);
  };
  add(cv::Size(int(unit * 16), int(unit * 9)));
  for (const cv::Size& s : sizes) chunks.push_back(rowsChunk(s.width, s.height));
  for (int side = int(std::sqrt(double(max_pixels))); side >= 16; side = side * 15 / 16)
    add(cv::Size(std::min(side, 4096), std::min(side, 4096)));
  sizes.erase(std::remove_if(sizes.begin(), sizes.end(), [&](cv::Size s) { return !fits(s); }), sizes.end());
  return sizes;
}

void VulkanSift::warmUp(int64_t max_pixels, int min_side, int part, int parts,
                        const std::function<void(int, int)>& progress) {
  if (parts < 1 || part < 0 || part >= parts)
    throw std::invalid_argument("VulkanSift::warmUp: part " + std::to_string(part) + " of " +
                                std::to_string(parts));
  std::vector<cv::Size> sizes;
  const std::vector<cv::Size> all = warmUpSizes(max_pixels, min_side);
  for (size_t i = size_t(part); i < all.size(); i += size_t(parts)) sizes.push_back(all[i]);
  // Blurred noise: blobs everywhere, so every stage after detection has keypoints to work on.
  cv::RNG rng(29 + uint64_t(part));
  for (size_t i = 0; i < sizes.size(); ++i) {
    cv::Mat noise(sizes[i], CV_8U), image;
    rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(noise, image, cv::Size(0, 0), 1.5);
    extract(image);
    if (progress) progress(int(i + 1), int(sizes.size()));
  }
}

void VulkanSift::recordDownsample(const Octave& prev, const Octave& oct) {
  const int L = options_.octave_layers, n = copied_levels_;
  // The n levels in one dispatch where their ranges fit a binding, else one each.
  auto span = [&](const Octave& o, int first) {
    return BufferRange(*o.levels, o.base + first * o.level_stride, (n - 1) * o.level_stride + o.level_bytes);
  };
  const uint64_t storage_limit = context_.device().max_storage_buffer_range;
  const bool together = span(prev, L).bytes() <= rangeLimit() && span(oct, 0).bytes() <= storage_limit;
  for (int i = 0; i < (together ? 1 : n); ++i)
    sequence_.dispatch(*downsample_,
                       {together ? span(prev, L) : prev.level(L + i), together ? span(oct, 0) : oct.level(i)},
                       imageGroups((oct.width + 7) / 8, oct.height),
                       DownsamplePush{prev.pitch, oct.width, oct.height, oct.pitch,
                                      static_cast<int32_t>(prev.level_stride / 16),
                                      static_cast<int32_t>(oct.level_stride / 16), together ? n : 1});
}

void VulkanSift::record(int width, int height) {
  Sequence& seq = sequence_;
  const int L = options_.octave_layers;
  const int first_octave = options_.upsample ? -1 : 0;
  const uint32_t n_octaves = static_cast<uint32_t>(octaves_.size());

  seq.begin();
  seq.timestamp("start");
  if (staging_) seq.copy(BufferRange(staging_, 0, input_.size()), input_);
  seq.fill(control_, 0);
  const Octave& last = octaves_.back();
  seq.fill(BufferRange(seen_, 0, (last.seen_word + last.seenWords(L)) * 4), 0);

  // Gaussian pyramid.
  const Octave& o0 = octaves_[0];
  const BufferRange input(input_, 0, inputPitch(width) * height);
  // The first octave's levels made from the input directly (polyphase kernels), the others
  // each from the level before it.
  int direct_levels = 0;
  // The first octave's last three levels write the second one's first three themselves where
  // all are polyphase levels and the second octave is not one of the fused small ones.
  const bool decimate_first = shape_.fuse_first_downsample && polyphase_ && polyphase_all_levels_ &&
                              copied_levels_ == 3 && first_small_ > 1;
  if (polyphase_) {
    direct_levels = polyphase_all_levels_ ? L + 3 : 1;
    // The row passes of up to rows_images_ levels at once, then their column passes. The
    // levels' radii grow: the last one splits every level's row segments, however many a
    // dispatch takes.
    const uint64_t rows_image = polyphaseRowsBytes(width, height);
    const int split_radius = polyphase_levels_[direct_levels - 1].radius;
    for (int first = 0; first < direct_levels; first += int(rows_images_)) {
      const int count = std::min(int(rows_images_), direct_levels - first);
      recordPolyphaseRows(input, width, height, size_t(first), size_t(count), split_radius);
      for (int i = first; i < first + count; ++i) {
        const BufferRange next = i >= L && decimate_first ? octaves_[1].level(i - L) : BufferRange();
        recordPolyphaseColumns(BufferRange(tmp_, (i - first) * rows_image, rows_image), height,
                               polyphase_levels_[i], o0.level(i), next.buffer ? &next : nullptr);
      }
    }
  } else {
    seq.dispatch(*init_, {input, o0.level(0)}, imageGroups((o0.width + 7) / 8, o0.height),
                 InitPush{width, height, o0.pitch, static_cast<int32_t>(inputPitch(width))});
    blur_.record(seq, o0.level(0), BufferRange(tmp_, 0, o0.level_bytes), o0.level(0), o0.width, o0.height,
                 o0.pitch, base_sigma_);
  }
  for (uint32_t o = 0; o < first_small_; ++o) {
    const Octave& oct = octaves_[o];
    if (o > 0 && !(o == 1 && decimate_first)) recordDownsample(octaves_[o - 1], oct);
    for (int i = o == 0 ? std::max(1, direct_levels) : copied_levels_; i < L + 3; ++i)
      blur_.record(seq, oct.level(i - 1), BufferRange(tmp_, 0, oct.level_bytes), oct.level(i), oct.width,
                   oct.height, oct.pitch, level_sigmas_[i]);
  }
  if (first_small_ < n_octaves) {
    // Bound from the first fused octave on: offsets in the push constants are relative to it.
    const uint64_t from = octaves_[first_small_].base;
    const Octave& last = octaves_.back();
    const uint64_t scratch = last.base + last.level_stride * (L + 3) - from;  // after the fused levels
    const Octave& prev = octaves_[first_small_ - 1];
    SmallOctavesPush push{prev.pitch,
                          static_cast<int32_t>(n_octaves - first_small_),
                          static_cast<int32_t>(scratch / 8),
                          static_cast<int32_t>(prev.level_stride / 8),
                          {}};
    for (size_t o = first_small_; o < n_octaves; ++o) {
      const Octave& oct = octaves_[o];
      int32_t* row = push.octaves[o - first_small_];
      row[0] = oct.width;
      row[1] = oct.height;
      row[2] = static_cast<int32_t>((oct.base - from) / 8);
      row[3] = static_cast<int32_t>(oct.level_stride / 8);
    }
    seq.dispatch(
        *small_octaves_,
        {BufferRange(*prev.levels, prev.base + L * prev.level_stride,
                     (copied_levels_ - 1) * prev.level_stride + prev.level_bytes),
         BufferRange(shared_levels_, from, scratch + octaves_[first_small_].level_stride), blur_weights_},
        {1}, push);
  }
  seq.timestamp("pyramid");

  // Only octaves with pixels inside the 5-pixel border can hold keypoints: the first
  // `searched` (the octaves shrink). The later stages skip the others.
  uint32_t searched = 0;
  while (searched < n_octaves && octaves_[searched].width > 10 && octaves_[searched].height > 10) ++searched;

  // The levels of octaves first .. last in one binding where they fit it (the other five
  // alias it, unread), else (first alone) one per level (levels past L + 2 alias the last).
  struct LevelBindings {
    uint32_t one_range;  // the kernel variant
    std::array<BufferRange, 6> levels;
  };
  auto levelBindings = [&](const Octave& first, const Octave& last) {
    const BufferRange all(*first.levels, first.base,
                          last.base + last.level_stride * (L + 2) + last.level_bytes - first.base);
    LevelBindings b{all.bytes() <= rangeLimit() ? 1u : 0u, {}};
    for (int i = 0; i < 6; ++i) b.levels[i] = b.one_range ? all : first.level(std::min(i, L + 2));
    return b;
  };
  // The stages after detection run once per group of octaves: all of them in one dispatch
  // where their levels share one binding (one_binding_), else octave by octave. Group g's
  // items form segment g of each list (the lists' per-octave slots count segments).
  struct Group {
    uint32_t first, last;
    uint32_t base0;  // where its level binding starts (4-byte texels, as the octave table)
    LevelBindings bindings;
  };
  std::vector<Group> groups;
  for (uint32_t o = 0; o < searched; ++o)
    if (!one_binding_ || o == 0)
      groups.push_back({o, o, static_cast<uint32_t>(octaves_[o].base / 4), {}});
    else
      groups.back().last = o;
  for (Group& g : groups) g.bindings = levelBindings(octaves_[g.first], octaves_[g.last]);
  const uint32_t segments = static_cast<uint32_t>(groups.size());

  // Extrema, octave after octave, each octave's parameters push constants (see detect.comp).
  const float threshold = std::floor(0.5 * options_.contrast_threshold / L * 255);
  for (uint32_t s = 0; s < segments; ++s)
    for (uint32_t o = groups[s].first; o <= groups[s].last; ++o) {
      const Octave& oct = octaves_[o];
      const uint32_t inner_h = static_cast<uint32_t>(oct.height - 10);
      // Invocation g tests pixels 8g + 1 .. 8g + 8 (those of them in 5 .. width - 6).
      const uint32_t per_row = static_cast<uint32_t>(oct.width + 1) / kDetectPixels;
      const LevelBindings b = levelBindings(oct, oct);
      const auto& g = b.levels;
      // Made on first use: few images take the per-level ones.
      auto& detect = detect_[b.one_range];
      if (!detect)
        detect = context_.kernel({"sift_detect",
                                  shaders::sift_detect,
                                  {Access::Texels4, Access::Texels4, Access::Texels4, Access::Texels4,
                                   Access::Texels4, Access::Texels4, Access::Write, Access::ReadWrite},
                                  sizeof(DetectPush),
                                  {lineWorkgroup(context_.device()), 1, 1},
                                  {static_cast<uint32_t>(L), b.one_range}});
      seq.dispatch(
          *detect, {g[0], g[1], g[2], g[3], g[4], g[5], detected_, control_},
          detect->gridFor(uint64_t(per_row) * inner_h),
          DetectPush{oct.width, oct.height, oct.pitch, static_cast<int32_t>(o), static_cast<int32_t>(s),
                     threshold, capacity_, static_cast<uint32_t>(oct.level_stride / 16)});
    }
  seq.timestamp("detect");

  // Each later stage: arguments from the previous list's segment counts, then one indirect
  // dispatch per group over its segment.
  const ArgsPush args_push{segments, capacity_};
  seq.dispatch(*args_[kDetected], {control_}, {1}, args_push);
  for (uint32_t s = 0; s < segments; ++s) {
    const Group& g = groups[s];
    const auto& v = g.bindings.levels;
    const RefinePush push{static_cast<int32_t>(s),
                          first_octave,
                          static_cast<float>(options_.contrast_threshold),
                          static_cast<float>(options_.edge_threshold),
                          static_cast<float>(options_.sigma),
                          capacity_,
                          g.base0};
    seq.dispatchIndirect(
        *refine_[g.bindings.one_range],
        {v[0], v[1], v[2], v[3], v[4], v[5], detected_, refined_, control_, seen_, octave_table_},
        BufferRange(control_, argsOffset(kDetected, s), 12), push);
  }
  seq.timestamp("refine");

  // Orientation and descriptors: per group, over its segment of `list`.
  auto overKeypoints = [&](const std::shared_ptr<const Kernel>* variants, const Buffer& in, const Buffer& out,
                           ListId list) {
    for (uint32_t s = 0; s < segments; ++s) {
      const Group& g = groups[s];
      const auto& v = g.bindings.levels;
      seq.dispatchIndirect(*variants[g.bindings.one_range],
                           {v[0], v[1], v[2], v[3], v[4], v[5], in, out, control_, octave_table_},
                           BufferRange(control_, argsOffset(list, s), 12),
                           KeypointPush{static_cast<int32_t>(s), capacity_, g.base0});
    }
  };
  seq.dispatch(*args_[kRefined], {control_}, {1}, args_push);
  overKeypoints(orientation_, refined_, oriented_, kRefined);
  seq.timestamp("orientation");

  // Refinement has dropped the exact duplicates (detections refined to the same point), as
  // OpenCV does before it keeps the strongest: descriptors are computed for the kept alone.
  seq.dispatch(*select_, {oriented_, selected_, control_}, {1},
               SelectPush{segments, capacity_, static_cast<uint32_t>(std::max(0, options_.max_features))});
  seq.timestamp("select");
  overKeypoints(descriptor_, selected_, descriptors_, kSelected);
  seq.timestamp("descriptors");
  seq.submit();
}

Features VulkanSift::extract(const cv::Mat& image) {
  const cv::Mat gray = toGray8(image);
  const auto t0 = std::chrono::steady_clock::now();
  prepare(gray.cols, gray.rows);

  // Pixels go up packed, four to a word, rows padded to 16 bytes; the kernels unpack them.
  const Buffer& upload_to = staging_ ? staging_ : input_;
  auto* dst = static_cast<uint8_t*>(upload_to.mapped());
  const size_t pitch = inputPitch(gray.cols);
  for (int y = 0; y < gray.rows; ++y) std::memcpy(dst + size_t(y) * pitch, gray.ptr(y), gray.cols);
  if (recorded_ && sequence_.canResubmit()) {
    sequence_.resubmit();
  } else {
    record(gray.cols, gray.rows);
    recorded_ = true;
  }
  sequence_.wait();
  times_ = sequence_.stageTimes();

  Control control{};
  download(context_, control_, &control, sizeof(control));
  const uint32_t stored = std::min(control.lists[kSelected].total, capacity_);
  dropped_ = 0;
  for (int list = kDetected; list <= kOriented; ++list)
    dropped_ += control.lists[list].total > capacity_ ? control.lists[list].total - capacity_ : 0;
  std::vector<DeviceKeypoint> raw = download<DeviceKeypoint>(context_, selected_, stored);
  // The descriptors are copied once, in their sorted order, from the buffer where the host sees
  // it (as download() reads it), else from a download.
  std::vector<float> downloaded;
  const float* all_descriptors = static_cast<const float*>(descriptors_.mapped());
  if (!all_descriptors && stored) {
    downloaded.resize(size_t(stored) * 128);
    download(context_, descriptors_, downloaded.data(), downloaded.size() * sizeof(float));
    all_descriptors = downloaded.data();
  }

  // The device kept detectAndCompute's keypoints (exact duplicates dropped, then the strongest
  // with ties), appended in no fixed order: sorted here by response, ties in keypointLess order.
  std::vector<Keypoint> keypoints(stored);
  for (uint32_t i = 0; i < stored; ++i)
    keypoints[i] = {raw[i].x, raw[i].y, raw[i].size, raw[i].angle, raw[i].response, raw[i].octave};
  std::vector<uint32_t> order(stored);
  for (uint32_t i = 0; i < stored; ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
    const Keypoint &p = keypoints[a], &q = keypoints[b];
    if (p.response != q.response) return p.response > q.response;
    if (keypointLess(p, q)) return true;
    if (keypointLess(q, p)) return false;
    return a < b;
  });

  Features f;
  f.image_width = gray.cols;
  f.image_height = gray.rows;
  f.descriptors = cv::Mat(static_cast<int>(order.size()), 128, CV_32F);
  f.keypoints.reserve(order.size());
  for (size_t r = 0; r < order.size(); ++r) {
    f.keypoints.push_back(keypoints[order[r]]);
    std::memcpy(f.descriptors.ptr<float>(static_cast<int>(r)), all_descriptors + size_t(order[r]) * 128,
                128 * sizeof(float));
  }
  times_.push_back(
      {"total (host clock)",
       std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count()});
  return f;
}

}  // namespace jaguar
