// Offline training of the encoding model (pipeline/encoding.hpp): PCA of a sample of the
// references' SIFT descriptors, then a diagonal GMM by EM on the projected sample. CPU only.
#pragma once

#include <cstdint>
#include <functional>
#include <opencv2/core.hpp>
#include <vector>

#include "pipeline/encoding.hpp"

namespace jaguar {

/// Rows drawn without replacement, uniformly from all images' descriptors together (CV_32F or
/// CV_8U, n x 128 each), at most `max_rows` of them (all when there are fewer), in a fixed
/// order for a given seed. Returned as float, one row per descriptor.
RowMatrixF sampleDescriptors(const std::vector<cv::Mat>& per_image, uint64_t max_rows, uint64_t seed);

/// Mean and the top `output_dims` eigenvectors of the covariance of `samples` (n x d, n >= 2,
/// output_dims <= d), by decreasing eigenvalue; each eigenvector's sign fixed so that its
/// largest-magnitude entry is positive (reproducible across runs and libraries).
Pca trainPca(const Eigen::Ref<const RowMatrixF>& samples, int output_dims);

struct GmmTrainingOptions {
  /// Components K (the paper: 32).
  int components = 32;
  /// EM stops after this many iterations at the latest.
  int max_iterations = 100;
  /// ... or when the average log-likelihood has changed by less than this, relative, in
  /// kSmallStepsToStop iterations in a row (0: never; run max_iterations).
  double tolerance = 1e-6;
  static constexpr int kSmallStepsToStop = 3;
  /// Variance floor per dimension: this fraction of the data's variance in that dimension
  /// (VLFeat's default lower bound is the same idea), so no component collapses on a point.
  double variance_floor = 1e-4;
  /// Seed of the k-means++ initialisation: the same seed and data give the same GMM.
  uint64_t seed = 1;
  /// Worker threads of the E and M steps (0 = std::thread::hardware_concurrency()).
  int threads = 0;
  /// Called after each EM iteration with (iteration from 1, average log-likelihood).
  std::function<void(int, double)> progress;

  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

struct GmmTrainingResult {
  Gmm gmm;
  double average_log_likelihood = 0;  ///< of the training data under `gmm`, per row
  int iterations = 0;
  bool converged = false;  ///< stopped by `tolerance` rather than `max_iterations`
};

/// EM for a diagonal GMM on rows of `data` (n x D, n >= components), initialised by k-means++
/// seeding (means), the data's variance (variances) and uniform weights. A component that
/// loses all its points is re-seeded at the row worst explained by the model.
GmmTrainingResult trainGmm(const Eigen::Ref<const RowMatrixF>& data, const GmmTrainingOptions& options = {});

struct EncodingTrainingOptions {
  /// PCA output dims D (the paper: 82 of 128).
  int pca_dims = 82;
  /// Descriptors sampled from all references to train both PCA and GMM.
  uint64_t max_samples = 1'000'000;
  uint64_t seed = 1;
  GmmTrainingOptions gmm;
};

/// sampleDescriptors -> trainPca -> project -> trainGmm, recorded with `features` (what
/// extracted the descriptors). Throws std::invalid_argument when there are too few
/// descriptors (fewer than max(2, gmm.components) in all).
EncodingModel trainEncodingModel(const std::vector<cv::Mat>& per_image, const FeatureSettings& features,
                                 const EncodingTrainingOptions& options = {});

}  // namespace jaguar
