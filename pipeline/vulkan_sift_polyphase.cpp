// VulkanSift's first octave when the input is doubled: the polyphase kernels that resize and
// blur in one (sift/upsample_rows.comp for the rows, upsample_columns.comp for the columns),
// their weights and how a line's segments split between their variants.
#include "pipeline/vulkan_sift_polyphase.hpp"

#include <algorithm>
#include <jaguar/shaders.hpp>

#include "pipeline/gaussian_blur.hpp"
#include "pipeline/vulkan_sift.hpp"

namespace jaguar {

using namespace sift_polyphase;

namespace {

// sift/upsample_rows.comp, upsample_columns.comp.
struct BasePush {
  int32_t width, height, segments;
  float weights[VulkanSift::kPolyphaseWeights];
};
static_assert(sizeof(BasePush) <= 128);
// The polyphase kernels' interior taps (radius + 3 for even radii, the push constants' 29
// weights) and upsample_rows' window (3 texels of 16 pixels) hold radius 26.
constexpr int kMaxPolyphaseRadius = 26;

// The polyphase kernels' interior taps for a blur of the 2x-resized line (sift/upsample_rows.comp):
// doubled pixel 2 e (at source e - 0.25) is sum_j h_0[j + K] src[e + j], j = -K .. radius + 1 - K,
// K = radius / 2 + 1: the blur's weights w[|d|] over the doubled pixels 2 e + d, each of which
// interpolates two source pixels (0.25 and 0.75 of e' - 1 and e' for d = 2 e', 0.75 and 0.25
// of e' and e' + 1 for d = 2 e' + 1), composed into one weight per source pixel. Phase 1 (2 e + 1)
// takes the mirror image, h_1[j] = h_0[-j].
std::vector<double> polyphaseTaps(double sigma) {
  const std::vector<float> w = deviceBlurWeights(sigma);
  const int radius = static_cast<int>(w.size()) - 1, K = radius / 2 + 1;
  std::vector<double> h(radius + 2, 0.0);
  for (int d = -radius; d <= radius; ++d) {
    const double wd = w[std::abs(d)];
    const int e = d >= 0 ? d / 2 : -((1 - d) / 2);  // floor(d / 2)
    if ((d & 1) == 0) {
      h[e - 1 + K] += 0.25 * wd;
      h[e + K] += 0.75 * wd;
    } else {
      h[e + K] += 0.75 * wd;
      h[e + 1 + K] += 0.25 * wd;
    }
  }
  return h;
}

// The interior kernels' weights: with the phases' sum and difference, doubled pixels 2 e and
// 2 e + 1 are P + M and P - M, P = g[0] src[e] + sum_j g[j] (src[e + j] + src[e - j]) and
// M = sum_j d[j] (src[e + j] - src[e - j]), j = 1 .. K, g[j] = (h_0[j] + h_0[-j]) / 2 and
// d[j] = (h_0[j] - h_0[-j]) / 2 (h_1[j] = h_0[-j]): three multiply-adds per tap and output pair
// where the phases took four. Returns g[0 .. K], then d[1 .. K] (K = radius / 2 + 1 bounds both
// phases' offsets: -K .. radius + 1 - K).
std::vector<float> polyphaseSumDifferenceTaps(double sigma) {
  const std::vector<double> h = polyphaseTaps(sigma);
  const int radius = static_cast<int>(h.size()) - 2, K = radius / 2 + 1;
  auto h0 = [&](int j) { return j >= -K && j <= radius + 1 - K ? h[j + K] : 0.0; };
  std::vector<float> out(2 * K + 1);
  for (int j = 0; j <= K; ++j) out[j] = static_cast<float>(j == 0 ? h0(0) : (h0(j) + h0(-j)) / 2);
  for (int j = 1; j <= K; ++j) out[K + j] = static_cast<float>((h0(j) - h0(-j)) / 2);
  return out;
}

// Source rows upsample_columns' EDGES variant needs at each end of a column, and more: the
// shader's EDGE_WINDOW (its ends' windows then stay apart).
int edgeRows(int radius) {
  const int top = 16 * (1 + ((radius + 1) / 2) / 8), edge = std::max(top, 2 * ((15 + radius) / 2) + 2);
  return edge + radius;
}

// Which segments of a line read their window without reflection or clamping (the kernels'
// interior variant) at a radius: [lo, lo + interior) of n; the others take the border variant
// or EDGES. e ranges over floor(d / 2) of the window's offsets d.
struct SegmentSplit {
  int lo = 0, interior = 0, n = 0;
};
SegmentSplit splitSegments(int radius, int n, int per_source, int outputs, int source_len) {
  const int emin = -(radius + 1) / 2, emax = (outputs - 1 + radius) / 2;
  const int lo = (1 - emin + per_source - 1) / per_source;  // per_source * s + emin - 1 >= 0
  const int hi_bound = source_len - 2 - emax;               // per_source * s + emax + 1 <= len - 1
  const int hi = hi_bound < 0 ? -1 : std::min(n - 1, hi_bound / per_source);
  return {lo, std::max(0, hi - lo + 1), n};
}

}  // namespace

bool VulkanSift::makePolyphaseLevels(size_t count) {
  const DeviceInfo& dev = context_.device();
  // The radii grow with the level: the last one made decides.
  if (!options_.upsample || !dev.shader_int64 ||
      gaussianRadius(total_sigmas_[count - 1]) > kMaxPolyphaseRadius)
    return false;
  for (size_t i = polyphase_levels_.size(); i < count; ++i) {
    PolyphaseLevel level;
    level.radius = gaussianRadius(total_sigmas_[i]);
    // The interior variants take the polyphase taps, the border variants the blur's weights.
    const std::vector<float> taps = polyphaseSumDifferenceTaps(total_sigmas_[i]);
    const std::vector<float> w = deviceBlurWeights(total_sigmas_[i]);
    std::copy(taps.begin(), taps.end(), level.interior_weights.begin());
    std::copy(w.begin(), w.end(), level.border_weights.begin());
    polyphase_levels_.push_back(std::move(level));
  }
  // The row kernels read every level's weights from one buffer, 64 floats a level (256 bytes:
  // a chunk of levels binds from its first, at any storage-buffer offset alignment).
  std::vector<float> weights(polyphase_levels_.size() * 64, 0.f);
  for (size_t i = 0; i < polyphase_levels_.size(); ++i) {
    const PolyphaseLevel& level = polyphase_levels_[i];
    std::copy(level.interior_weights.begin(), level.interior_weights.end(), weights.begin() + 64 * i);
    std::copy(level.border_weights.begin(), level.border_weights.end(), weights.begin() + 64 * i + 32);
  }
  polyphase_weights_ =
      Buffer(context_, weights.size() * sizeof(float), MemoryUsage::Device, "sift polyphase weights");
  upload(context_, polyphase_weights_, weights.data(), weights.size() * sizeof(float));
  return true;
}

void VulkanSift::recordPolyphaseRows(BufferRange input, int width, int height, size_t first, size_t count,
                                     int split_radius) {
  Sequence& seq = sequence_;
  const SegmentSplit sp = splitSegments(split_radius, (width + 15) / 16, 16, 32, width);
  // Segments of 16 source pixels (32 outputs) per source row, into the levels' rows images.
  const uint64_t image = polyphaseRowsBytes(width, height);
  const BufferRange images(tmp_, 0, count * image);
  const BufferRange level_weights(polyphase_weights_, first * 64 * sizeof(float), count * 64 * sizeof(float));
  const uint32_t wg = lineWorkgroup(context_.device());
  const uint64_t rows = uint64_t(height);
  // Levels first .. first + levels - 1 in one kernel (variant 0 interior, 1 border segments,
  // 2 EDGES), from the context's cache.
  auto kernel = [&](uint32_t variant, size_t from, size_t levels) -> const Kernel& {
    std::vector<uint32_t> constants{uint32_t(polyphase_levels_[from].radius), variant, uint32_t(levels)};
    for (size_t i = 1; i < kRowsLevels; ++i)
      constants.push_back(i < levels ? uint32_t(polyphase_levels_[from + i].radius) : 0u);
    constants.push_back(uint32_t(split_radius));
    return *context_.kernel({"sift_upsample_rows",
                             shaders::sift_upsample_rows,
                             {Access::Texels4, Access::Write, Access::Read},
                             sizeof(BasePush),
                             {wg, 1, 1},
                             constants});
  };
  BasePush push{width, height, 0, {}};
  if (sp.interior > 0) {
    push.segments = sp.lo << 16;
    const Kernel& k = kernel(0, first, count);
    seq.dispatch(k, {input, images, level_weights}, k.gridFor(rows * uint64_t(sp.interior)), push);
  }
  // EDGES where each end's four texels lie in its row (sift/upsample_rows.comp).
  if (shape_.polyphase_edges && sp.interior > 0 && width >= 64) {
    push.segments = 32 * (sp.lo + sp.interior);  // the end's first output
    const Kernel& k = kernel(2, first, count);
    seq.dispatch(k, {input, images, level_weights}, k.gridFor(rows), push);
  } else if (sp.n - sp.interior > 0) {
    push.segments = sp.interior > 0 ? sp.lo | (sp.interior << 16) : 0;
    for (size_t i = 0; i < count; ++i) {
      const PolyphaseLevel& level = polyphase_levels_[first + i];
      std::copy(level.border_weights.begin(), level.border_weights.end(), push.weights);
      const Kernel& k = kernel(1, first + i, 1);
      seq.dispatch(k, {input, BufferRange(tmp_, i * image, image), level_weights},
                   k.gridFor(rows * uint64_t(sp.n - sp.interior)), push);
    }
  }
}

void VulkanSift::recordPolyphaseColumns(BufferRange rows, int height, PolyphaseLevel& level, BufferRange out,
                                        const BufferRange* half) {
  Sequence& seq = sequence_;
  const Octave& o0 = octaves_[0];
  const int radius = level.radius;
  BasePush interior_push{o0.width, height, 0, {}}, border_push = interior_push;
  std::copy(level.interior_weights.begin(), level.interior_weights.end(), interior_push.weights);
  std::copy(level.border_weights.begin(), level.border_weights.end(), border_push.weights);
  // The kernels (variant 0 interior, 1 border segments, 2 EDGES: both ends of a column; they
  // bind the next octave's level too, HALF with `half`, else unused: the level again).
  auto kernel = [&](uint32_t variant) -> const Kernel& {
    auto& slot = level.kernels[half ? 1 : 0][variant];
    if (!slot)
      slot = context_.kernel({"sift_upsample_columns",
                              shaders::sift_upsample_columns,
                              {Access::Texels4, Access::Write, Access::Write},
                              sizeof(BasePush),
                              {lineWorkgroup(context_.device()), 1, 1},
                              {uint32_t(radius), variant, half ? 1u : 0u}});
    return *slot;
  };
  // Segments of 16 output rows (8 source rows) per 8 columns.
  const SegmentSplit sp = splitSegments(radius, (o0.height + 15) / 16, 8, 16, height);
  const uint64_t lines = uint64_t(o0.width + 7) / 8;
  const BufferRange also = half ? *half : out;
  auto dispatch = [&](uint32_t variant, uint64_t segments, const BasePush& push) {
    const Kernel& k = kernel(variant);
    seq.dispatch(k, {rows, out, also}, k.gridFor(lines * segments), push);
  };
  if (sp.interior > 0) {
    interior_push.segments = sp.lo << 16;
    dispatch(0, uint64_t(sp.interior), interior_push);
  }
  // EDGES where both ends' windows stay apart.
  if (shape_.polyphase_edges && sp.interior > 0 && height >= edgeRows(radius)) {
    border_push.segments = 16 * (sp.lo + sp.interior);  // the bottom's first row
    dispatch(2, 2, border_push);
  } else if (sp.n - sp.interior > 0) {
    border_push.segments = sp.interior > 0 ? sp.lo | (sp.interior << 16) : 0;
    dispatch(1, uint64_t(sp.n - sp.interior), border_push);
  }
}

}  // namespace jaguar
