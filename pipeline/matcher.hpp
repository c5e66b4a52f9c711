// Descriptor matching: the two nearest train descriptors of every query descriptor (brute
// force, L2) and Lowe's ratio test, behind one interface with a Vulkan and a CPU (OpenCV)
// implementation that give the same matches.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

/// Columns of a descriptor row (SIFT's 4x4x8 histogram; see pipeline/features.hpp).
inline constexpr int kDescriptorLength = 128;

struct MatchOptions {
  /// Lowe's ratio test: a query's nearest train descriptor is a match when d1 < ratio * d2,
  /// d1 and d2 the L2 distances (not squared) to the nearest and second nearest. 0.8 is
  /// Lowe's value (IJCV 2004, fig. 11: it drops 90% of the false matches and under 5% of the
  /// correct ones). Must lie in (0, 1].
  float ratio = 0.8f;

  /// Throws std::invalid_argument when ratio is outside (0, 1] or not a number.
  void check() const;
};

/// The two nearest train rows of one query row, nearest first.
///
/// Ties: of equal distances the lower train index comes first, which is what cv::BFMatcher
/// does (it visits train rows in order and only a strictly smaller distance displaces a kept
/// one). A train set of one row has no second neighbour: second = kNone and second_distance =
/// +inf, so the ratio test keeps the nearest (OpenCV's knnMatch returns one neighbour there).
struct NearestTwo {
  static constexpr int kNone = -1;
  int best = kNone;    ///< train row, kNone when the train set is empty
  int second = kNone;  ///< train row, kNone when the train set has fewer than two rows
  float best_distance = std::numeric_limits<float>::infinity();    ///< L2, not squared
  float second_distance = std::numeric_limits<float>::infinity();  ///< L2, not squared
  bool operator==(const NearestTwo&) const = default;
};

/// Checks a descriptor matrix and returns it as a continuous CV_32F N x 128 matrix (a view
/// when it already is one). Accepted: CV_32FC1 or CV_8UC1 with 128 columns, or an empty
/// matrix (no descriptors, any type). Throws std::invalid_argument naming `what` otherwise.
cv::Mat descriptorsAsFloat(const cv::Mat& descriptors, const char* what);
/// The same check, returning a continuous CV_8U N x 128 matrix (a view when it already is
/// one; float values rounded and saturated, exact for SIFT's integers 0..255).
cv::Mat descriptorsAsBytes(const cv::Mat& descriptors, const char* what);

/// Lowe's ratio test on 2-NN results: a cv::DMatch{queryIdx, trainIdx, L2 distance} for each
/// query whose nearest passes (best_distance < ratio * second_distance), by queryIdx.
std::vector<cv::DMatch> ratioTest(const std::vector<NearestTwo>& nearest, const MatchOptions& options);

/// Brute-force matcher of 128-float descriptors (pipeline/features.hpp) by L2 distance.
class DescriptorMatcher {
 public:
  virtual ~DescriptorMatcher() = default;

  /// The two nearest train rows of every query row (result[i] for query row i). query and
  /// train: see descriptorsAsFloat; no query rows give an empty result, no train rows a
  /// result of kNone entries.
  virtual std::vector<NearestTwo> nearestTwo(const cv::Mat& query, const cv::Mat& train) = 0;
  /// nearestTwo of one query set against each of several train sets: result[s][i] for train
  /// set s. This default makes one call per set; VulkanMatcher does all in one submission.
  virtual std::vector<std::vector<NearestTwo>> nearestTwoBatch(const cv::Mat& query,
                                                               const std::vector<cv::Mat>& trains);

  /// The query rows whose nearest train row passes the ratio test, as
  /// cv::DMatch{queryIdx, trainIdx, L2 distance}, ordered by queryIdx. Both implementations
  /// share this test (ratioTest), so their matches differ only where nearestTwo does.
  std::vector<cv::DMatch> match(const cv::Mat& query, const cv::Mat& train, const MatchOptions& options = {});
  /// match against several train sets at once (nearestTwoBatch): result[s] for train set s.
  std::vector<std::vector<cv::DMatch>> matchBatch(const cv::Mat& query, const std::vector<cv::Mat>& trains,
                                                  const MatchOptions& options = {});

  virtual std::string name() const = 0;
  /// Times (ms) of the last nearestTwo/match by stage: device timestamps on Vulkan, host
  /// clock on CPU.
  const std::vector<StageTime>& lastTimes() const { return times_; }

 protected:
  std::vector<StageTime> times_;
};

/// cv::BFMatcher(cv::NORM_L2).knnMatch with k = 2: the oracle and the CPU backend.
class CpuMatcher : public DescriptorMatcher {
 public:
  std::vector<NearestTwo> nearestTwo(const cv::Mat& query, const cv::Mat& train) override;
  std::string name() const override { return "cpu (OpenCV BFMatcher)"; }
};

/// Work shape of VulkanMatcher, chosen per device (forDevice). Defaults: a GPU's.
struct MatcherShape {
  /// Invocations per workgroup.
  uint32_t workgroup = 64;
  /// Query descriptors per invocation, kept in registers: each train value loaded serves
  /// this many distances. CPU drivers need many (their loads are expensive), GPUs few
  /// (registers are what limits their occupancy).
  uint32_t queries_per_invocation = 1;
  /// Float kernel only: train rows (512 bytes each) staged through shared memory per step;
  /// 0 reads train rows straight from the storage buffer.
  uint32_t tile_rows = 16;
  /// Run bf_knn2_u8.comp (descriptors as bytes, 4x fewer loads) when every value of both
  /// sets is an integer in 0..255, as SIFT descriptors are; otherwise, and when false, the
  /// float kernel bf_knn2.comp.
  bool byte_kernel = false;
  /// The train set is cut into pieces (merged by a second kernel) until about this many
  /// workgroups run, so that few queries still occupy the device.
  uint32_t target_workgroups = 512;
  /// Pieces of fewer train rows than this are not worth a split.
  uint32_t min_piece_rows = 64;
  /// Largest storage-buffer range bound at once; 0 = the device's maxStorageBufferRange.
  /// Tests set it small to exercise chunking of the train and query sets.
  uint64_t max_binding_bytes = 0;

  static MatcherShape forDevice(const DeviceInfo& device);
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// shaders/match/bf_knn2.comp or bf_knn2_u8.comp (one dispatch per window of train rows that
/// fits maxStorageBufferRange, usually one) and, when a train set is cut into pieces,
/// shaders/match/knn2_merge.comp; all in one submission, also for a batch of train sets.
/// The device returns squared distances and the host takes the square roots, so for
/// integer-valued descriptors distances and matches are bit-identical to CpuMatcher's. (One
/// exception, beyond what SIFT produces: OpenCV compares the square roots, so above an L2
/// distance of 2048, where distinct integer squares can round to the same float root, it sees
/// a tie that the device, comparing squares, does not. Normalised SIFT descriptors lie within
/// 512 * sqrt(2) ~ 724 of each other.)
/// Buffers are reused across calls and grown on demand. Not thread-safe.
class VulkanMatcher : public DescriptorMatcher {
 public:
  explicit VulkanMatcher(Context& context);
  VulkanMatcher(Context& context, const MatcherShape& shape);

  std::vector<NearestTwo> nearestTwo(const cv::Mat& query, const cv::Mat& train) override;
  std::vector<std::vector<NearestTwo>> nearestTwoBatch(const cv::Mat& query,
                                                       const std::vector<cv::Mat>& trains) override;
  std::string name() const override { return "vulkan (" + context_.device().name + ")"; }
  const MatcherShape& shape() const { return shape_; }

 private:
  Context& context_;
  MatcherShape shape_;
  std::shared_ptr<const Kernel> knn_float_, knn_bytes_, merge_;
  Sequence sequence_;
  Buffer queries_, train_, plan_, partial_, result_;  // reused across calls; grown on demand
};

}  // namespace jaguar
