// Batched RANSAC scoring of homographies: for each of many sets of point pairs, the most
// inliers that any of a fixed number of hypotheses (homographies through 4 of its pairs) has.
// The shortlist's spatial re-ranking scores its candidates so, all at once. The Vulkan and the
// CPU implementation draw the same samples (a counter-based hash of seed, set and hypothesis)
// and do the same float arithmetic, so they give the same counts.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

/// A point of one image and its match in another: (from_x, from_y) -> (to_x, to_y), pixels.
struct PointPair {
  float from_x = 0, from_y = 0, to_x = 0, to_y = 0;
};

struct HomographyRansacOptions {
  /// Hypotheses drawn per set (all are scored: no early stop).
  int hypotheses = 200;
  /// A pair is an inlier when the homography maps its `from` within this distance of `to`.
  float threshold_px = 6;
  /// Sets of fewer pairs score 0.
  int min_pairs = 8;
  /// Seeds the samples: the same seed, the same hypotheses.
  uint32_t seed = 0x9E3779B9u;

  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// Point pairs of several sets, one after another: set s is pairs[offsets[s] .. offsets[s + 1]).
struct PointPairSets {
  std::vector<PointPair> pairs;
  std::vector<uint32_t> offsets{0};

  size_t sets() const { return offsets.size() - 1; }
  /// Appends a set.
  void add(std::span<const PointPair> set);
};

/// The inliers of hypothesis `h` of set `s` (pairs: that set's), and whether its sample was
/// usable: 4 distinct pairs, no three collinear, and the same orientation of each triangle in
/// both images (a camera does not mirror a plane). The CPU implementation, and the oracle.
int scoreHypothesis(std::span<const PointPair> pairs, uint32_t s, uint32_t h,
                    const HomographyRansacOptions& options, bool* usable = nullptr);

class HomographyRansac {
 public:
  virtual ~HomographyRansac() = default;
  /// Per set, the largest inlier count of its hypotheses (0 below options.min_pairs).
  virtual std::vector<int> bestInliers(const PointPairSets& sets, const HomographyRansacOptions& options) = 0;
  virtual std::string name() const = 0;
  /// Times (ms) of the last call by stage: device timestamps on Vulkan, none on CPU.
  const std::vector<StageTime>& lastTimes() const { return times_; }
  /// Empties lastTimes(), for a caller that may not call bestInliers before reading them.
  void clearTimes() { times_.clear(); }

 protected:
  std::vector<StageTime> times_;
};

/// scoreHypothesis over every set and hypothesis, the sets on all cores. Thread-safe.
class CpuHomographyRansac : public HomographyRansac {
 public:
  std::vector<int> bestInliers(const PointPairSets& sets, const HomographyRansacOptions& options) override;
  std::string name() const override { return "cpu"; }
};

/// shaders/search/homography_ransac.comp: one invocation per (set, hypothesis), each set's
/// best count raised by atomicMax; one submission, the counts read back. Buffers are reused
/// across calls and grown on demand. Not thread-safe.
class VulkanHomographyRansac : public HomographyRansac {
 public:
  explicit VulkanHomographyRansac(Context& context);
  std::vector<int> bestInliers(const PointPairSets& sets, const HomographyRansacOptions& options) override;
  std::string name() const override { return "vulkan (" + context_.device().name + ")"; }

 private:
  Context& context_;
  std::shared_ptr<const Kernel> kernel_;
  Sequence sequence_;
  Buffer pairs_, offsets_, best_;  // reused across calls; grown on demand
};

}  // namespace jaguar
