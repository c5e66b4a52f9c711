// Batched homography RANSAC: the hypotheses (shared with shaders/search/homography_ransac.comp,
// operation for operation), the CPU scorer and the Vulkan one.
#include "pipeline/homography_ransac.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <jaguar/shaders.hpp>
#include <stdexcept>

#include "pipeline/parallel.hpp"
#include "runtime/error.hpp"

namespace jaguar {

namespace {

// Coordinates are centred on the sample's first pair and scaled by this power of two (exact),
// so that the fit's products stay near 1 in float: no overflow, no division anywhere. The
// threshold is scaled alike.
constexpr float kScale = 1.0f / 1024.0f;
constexpr int kDrawAttempts = 16;  // draws per sample point before a sample is given up

// The push constants of homography_ransac.comp.
struct RansacPush {
  uint32_t sets;
  uint32_t hypotheses;
  uint32_t seed;
  uint32_t min_pairs;
  float threshold2;  // (threshold_px * kScale)^2
};

uint32_t mix(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

float cross(float ax, float ay, float bx, float by, float cx, float cy) {
  const float ux = bx - ax, uy = by - ay, vx = cx - ax, vy = cy - ay;
  const float p = ux * vy;
  const float q = uy * vx;
  return p - q;
}

// The homography (row-major, times a scale) taking the unit square's corners (0,0), (1,0),
// (1,1), (0,1) to p[0..3] (Heckbert's square-to-quad, multiplied through by its denominator).
std::array<float, 9> squareToQuad(const float* x, const float* y) {
  const float dx1 = x[1] - x[2], dx2 = x[3] - x[2], dx3 = x[0] - x[1] + x[2] - x[3];
  const float dy1 = y[1] - y[2], dy2 = y[3] - y[2], dy3 = y[0] - y[1] + y[2] - y[3];
  const float den = dx1 * dy2 - dx2 * dy1;
  const float g = dx3 * dy2 - dx2 * dy3;
  const float h = dx1 * dy3 - dx3 * dy1;
  return {(x[1] - x[0]) * den + g * x[1],
          (x[3] - x[0]) * den + h * x[3],
          x[0] * den,
          (y[1] - y[0]) * den + g * y[1],
          (y[3] - y[0]) * den + h * y[3],
          y[0] * den,
          g,
          h,
          den};
}

// The adjugate (the inverse times the determinant) of a row-major 3x3 matrix.
std::array<float, 9> adjugate(const std::array<float, 9>& m) {
  return {m[4] * m[8] - m[5] * m[7], m[2] * m[7] - m[1] * m[8], m[1] * m[5] - m[2] * m[4],
          m[5] * m[6] - m[3] * m[8], m[0] * m[8] - m[2] * m[6], m[2] * m[3] - m[0] * m[5],
          m[3] * m[7] - m[4] * m[6], m[1] * m[6] - m[0] * m[7], m[0] * m[4] - m[1] * m[3]};
}

std::array<float, 9> multiply(const std::array<float, 9>& a, const std::array<float, 9>& b) {
  std::array<float, 9> c{};
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) {
      const float p0 = a[r * 3 + 0] * b[0 * 3 + k];
      const float p1 = a[r * 3 + 1] * b[1 * 3 + k];
      const float p2 = a[r * 3 + 2] * b[2 * 3 + k];
      c[r * 3 + k] = (p0 + p1) + p2;
    }
  return c;
}

}  // namespace

void HomographyRansacOptions::check() const {
  if (hypotheses < 1 || hypotheses > 65536)
    throw std::invalid_argument("HomographyRansacOptions::hypotheses must lie in [1, 65536]");
  if (!(threshold_px > 0) || !std::isfinite(threshold_px))
    throw std::invalid_argument("HomographyRansacOptions::threshold_px must be a positive number");
  if (min_pairs < 4) throw std::invalid_argument("HomographyRansacOptions::min_pairs must be at least 4");
}

void PointPairSets::add(std::span<const PointPair> set) {
  pairs.insert(pairs.end(), set.begin(), set.end());
  offsets.push_back(uint32_t(pairs.size()));
}

int scoreHypothesis(std::span<const PointPair> pairs, uint32_t s, uint32_t h,
                    const HomographyRansacOptions& options, bool* usable) {
  if (usable) *usable = false;
  const uint32_t n = uint32_t(pairs.size());
  if (n < 4) return 0;
  // The sample: 4 distinct pairs drawn by the hash.
  uint32_t state = mix(options.seed ^ mix(s * 0x9E3779B1u + mix(h)));
  std::array<uint32_t, 4> pick{};
  for (int k = 0; k < 4; ++k) {
    bool found = false;
    for (int attempt = 0; attempt < kDrawAttempts && !found; ++attempt) {
      state = mix(state + 0x6D2B79F5u);
      const uint32_t i = state % n;
      found = true;
      for (int j = 0; j < k; ++j) found = found && pick[size_t(j)] != i;
      if (found) pick[size_t(k)] = i;
    }
    if (!found) return 0;
  }
  const PointPair& origin = pairs[pick[0]];
  float ax[4], ay[4], bx[4], by[4];
  for (int k = 0; k < 4; ++k) {
    const PointPair& p = pairs[pick[size_t(k)]];
    ax[k] = (p.from_x - origin.from_x) * kScale;
    ay[k] = (p.from_y - origin.from_y) * kScale;
    bx[k] = (p.to_x - origin.to_x) * kScale;
    by[k] = (p.to_y - origin.to_y) * kScale;
  }
  // Every triangle of the sample turns the same way in both images, and none is flat.
  constexpr int kTriangles[4][3] = {{0, 1, 2}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}};
  for (const auto& t : kTriangles) {
    const float ca = cross(ax[t[0]], ay[t[0]], ax[t[1]], ay[t[1]], ax[t[2]], ay[t[2]]);
    const float cb = cross(bx[t[0]], by[t[0]], bx[t[1]], by[t[1]], bx[t[2]], by[t[2]]);
    if (!(ca * cb > 0)) return 0;
  }
  std::array<float, 9> H = multiply(squareToQuad(bx, by), adjugate(squareToQuad(ax, ay)));
  // The sample's first point maps to the origin with w = H[8]: positive in front of the camera.
  if (!(H[8] != 0)) return 0;
  if (H[8] < 0)
    for (float& v : H) v = -v;
  if (usable) *usable = true;
  const float t2 = (options.threshold_px * kScale) * (options.threshold_px * kScale);
  int inliers = 0;
  for (const PointPair& p : pairs) {
    const float x = (p.from_x - origin.from_x) * kScale, y = (p.from_y - origin.from_y) * kScale;
    const float tx = (p.to_x - origin.to_x) * kScale, ty = (p.to_y - origin.to_y) * kScale;
    const float X = (H[0] * x + H[1] * y) + H[2];
    const float Y = (H[3] * x + H[4] * y) + H[5];
    const float W = (H[6] * x + H[7] * y) + H[8];
    const float ex = X - tx * W, ey = Y - ty * W;
    const float e2 = ex * ex + ey * ey;
    const float limit = t2 * (W * W);
    inliers += W > 0 && e2 <= limit ? 1 : 0;
  }
  return inliers;
}

std::vector<int> CpuHomographyRansac::bestInliers(const PointPairSets& sets,
                                                  const HomographyRansacOptions& options) {
  options.check();
  times_.clear();
  std::vector<int> best(sets.sets(), 0);
  parallelFor(
      int64_t(sets.sets()),
      [&](int64_t begin, int64_t end) {
        for (int64_t s = begin; s < end; ++s) {
          const std::span<const PointPair> set(sets.pairs.data() + sets.offsets[size_t(s)],
                                               sets.offsets[size_t(s) + 1] - sets.offsets[size_t(s)]);
          if (set.size() < size_t(options.min_pairs)) continue;
          int top = 0;
          for (int h = 0; h < options.hypotheses; ++h)
            top = std::max(top, scoreHypothesis(set, uint32_t(s), uint32_t(h), options));
          best[size_t(s)] = top;
        }
      },
      1);
  return best;
}

namespace {
constexpr uint32_t kWorkgroup = 64;
}

VulkanHomographyRansac::VulkanHomographyRansac(Context& context) : context_(context), sequence_(context) {
  kernel_ = context.kernel({"homography_ransac",
                            shaders::search_homography_ransac,
                            {Access::Read, Access::Read, Access::ReadWrite},
                            sizeof(RansacPush),
                            {kWorkgroup, 1, 1},
                            {}});
}

std::vector<int> VulkanHomographyRansac::bestInliers(const PointPairSets& sets,
                                                     const HomographyRansacOptions& options) {
  options.check();
  times_.clear();
  const size_t n = sets.sets();
  if (n == 0) return {};
  if (sets.pairs.size() >= (uint64_t(1) << 32) / sizeof(PointPair))
    throw std::invalid_argument("VulkanHomographyRansac: too many point pairs");
  const uint64_t pair_bytes = std::max<uint64_t>(sets.pairs.size(), 1) * sizeof(PointPair);
  const uint64_t offset_bytes = sets.offsets.size() * sizeof(uint32_t), best_bytes = n * sizeof(uint32_t);
  const uint64_t limit = context_.device().max_storage_buffer_range;
  if (pair_bytes > limit)
    throw DeviceLimitError("VulkanHomographyRansac: " + std::to_string(pair_bytes) +
                           " bytes of point pairs exceed one storage-buffer binding on " +
                           context_.device().name);
  ensureCapacity(context_, pairs_, pair_bytes, "ransac pairs");
  ensureCapacity(context_, offsets_, offset_bytes, "ransac offsets");
  ensureCapacity(context_, best_, best_bytes, "ransac best");
  if (!sets.pairs.empty()) upload<PointPair>(context_, pairs_, sets.pairs);
  upload<uint32_t>(context_, offsets_, sets.offsets);
  const float t = options.threshold_px * kScale;
  const RansacPush push{uint32_t(n), uint32_t(options.hypotheses), options.seed, uint32_t(options.min_pairs),
                        t * t};
  const BufferRange best(best_, 0, best_bytes);
  sequence_.begin();
  sequence_.fill(best, 0);
  sequence_.timestamp("start");
  sequence_.dispatch(*kernel_,
                     {BufferRange(pairs_, 0, pair_bytes), BufferRange(offsets_, 0, offset_bytes), best},
                     kernel_->gridFor(uint64_t(n) * uint64_t(options.hypotheses)), push);
  sequence_.timestamp("spatial ransac");
  sequence_.eval();
  times_ = sequence_.stageTimes();
  const std::vector<uint32_t> counts = download<uint32_t>(context_, best_, n);
  return std::vector<int>(counts.begin(), counts.end());
}

}  // namespace jaguar
