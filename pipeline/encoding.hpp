// The compact image representation of the paper: SIFT descriptors -> PCA (128 -> 82) ->
// improved Fisher vector over a diagonal GMM (2 x 32 x 82 = 5248 dims), behind one interface
// with a Vulkan and a CPU (Eigen) implementation. Training lives in index_builder/.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <string>
#include <vector>

#include "pipeline/features.hpp"
#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

/// Row-major float matrix: one row per descriptor (or per image), as cv::Mat and the device
/// buffers hold them.
using RowMatrixF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// A PCA projection: y = components * (x - mean).
struct Pca {
  Eigen::VectorXf mean;         ///< input dims (128 for SIFT)
  RowMatrixF components;        ///< output dims x input dims: orthonormal rows, by decreasing variance
  Eigen::VectorXf eigenvalues;  ///< output dims: variance of the training data along each row

  int inputDims() const { return static_cast<int>(mean.size()); }
  int outputDims() const { return static_cast<int>(components.rows()); }
  /// Projects rows of x (n x inputDims) to n x outputDims, in float (Eigen).
  RowMatrixF project(const Eigen::Ref<const RowMatrixF>& x) const;
  /// Throws std::invalid_argument when shapes disagree or values are not finite.
  void check() const;
};

/// A Gaussian mixture with diagonal covariances.
struct Gmm {
  Eigen::VectorXf weights;  ///< K priors, summing to 1
  RowMatrixF means;         ///< K x D
  RowMatrixF variances;     ///< K x D, diagonal covariances, all > 0

  int components() const { return static_cast<int>(weights.size()); }
  int dims() const { return static_cast<int>(means.cols()); }
  /// Throws std::invalid_argument when shapes disagree, a weight is negative or the weights
  /// do not sum to 1 (within 1e-3), or a variance is not positive.
  void check() const;

  /// Posterior of each component for each row of x (n x D): posteriors is resized to n x K,
  /// row i summing to 1. Returns the sum over rows of log p(x_i), natural log, with the full
  /// normalisation (-D/2 log 2 pi). Log-sum-exp per row (stable for any distance); components
  /// with a weight under kMinWeight get posterior 0, as in VLFeat (VL_GMM_MIN_PRIOR).
  double posteriors(const Eigen::Ref<const RowMatrixF>& x, RowMatrixF& posteriors) const;
  /// Mean log-likelihood per row of x (0 rows: 0).
  double averageLogLikelihood(const Eigen::Ref<const RowMatrixF>& x) const;

  static constexpr float kMinWeight = 1e-6f;
};

/// What produced the descriptors a model was trained on: a model only fits descriptors of the
/// same kind, so it records this and encoding checks it (requireCompatible).
struct FeatureSettings {
  std::string extractor;  ///< FeatureExtractor::name(): "vulkan-sift" or "opencv-sift"
  SiftOptions sift;

  static FeatureSettings of(const FeatureExtractor& extractor) {
    return {extractor.name(), extractor.options()};
  }
  /// One line: "opencv-sift (max_features=1000 upsample=1 ...)".
  std::string describe() const;
  bool operator==(const FeatureSettings&) const = default;
};

/// Whether descriptors from another SIFT implementation than the model's may be encoded.
/// VulkanSift's descriptors are built to be interchangeable with OpenCvSift's (97-99% of the
/// keypoints identical, see pipeline/vulkan_sift.hpp), so this is a reasonable choice, but it
/// must be made explicitly.
enum class ExtractorPolicy { RequireSame, AllowOther };

/// Throws std::invalid_argument, naming both settings, when `used` differs from `trained` in
/// any SIFT option, or in the extractor unless policy is AllowOther.
void requireCompatible(const FeatureSettings& trained, const FeatureSettings& used, ExtractorPolicy policy);

/// Everything encoding needs: the PCA and GMM and the features they were trained on.
struct EncodingModel {
  FeatureSettings features;
  Pca pca;
  Gmm gmm;

  /// Length of the Fisher vector: 2 x components x PCA output dims.
  int fisherDims() const { return 2 * gmm.components() * pca.outputDims(); }
  /// Pca::check, Gmm::check, and the GMM's dims equal to the PCA's output dims.
  void check() const;

  /// A self-describing little-endian byte string (magic, format version, settings, arrays);
  /// the index file stores it as a section.
  std::vector<uint8_t> serialize() const;
  /// The inverse; throws std::runtime_error saying what is wrong (magic, version, truncation,
  /// shapes) for anything serialize() did not write.
  static EncodingModel deserialize(std::span<const uint8_t> bytes);
};

/// Encodes a set of descriptors as one improved Fisher vector, with VLFeat's formula and
/// layout (vl_fisher_encode, VL_FISHER_FLAG_IMPROVED), for a model with K components and PCA
/// output dims D:
///   y_i = PCA(x_i), q_ik = posterior of component k (terms with q_ik < 1e-6 are skipped,
///   components with weight < 1e-6 are skipped entirely: their blocks stay 0),
///   u_k = 1 / (N sqrt(w_k))  sum_i q_ik (y_i - mu_k) / sigma_k
///   v_k = 1 / (N sqrt(2 w_k)) sum_i q_ik ((y_i - mu_k)^2 / sigma_k^2 - 1)
///   fv = [u_0 .. u_{K-1}, v_0 .. v_{K-1}], then signed square root, then L2 normalisation.
/// Zero descriptors give the all-zero vector (VLFeat's too): it carries no information and must
/// be kept out of a search (an all-zero vector is near every unit vector under L2). One
/// descriptor gives a unit vector like any other.
class FisherEncoder {
 public:
  virtual ~FisherEncoder() = default;

  /// PCA projections of the rows of `descriptors` (CV_32F or CV_8U, n x 128): n x D.
  virtual RowMatrixF project(const cv::Mat& descriptors) = 0;
  /// The Fisher vector of one image's descriptors (see the class comment): fisherDims() floats.
  std::vector<float> encode(const cv::Mat& descriptors);
  /// Fisher vectors of many images at once: row b encodes sets[b].
  virtual RowMatrixF encodeBatch(const std::vector<cv::Mat>& sets) = 0;

  const EncodingModel& model() const { return model_; }
  virtual std::string name() const = 0;
  /// Times (ms) of the last call by stage: device timestamps on Vulkan, host clock on CPU.
  const std::vector<StageTime>& lastTimes() const { return times_; }

 protected:
  explicit FisherEncoder(EncodingModel model);
  EncodingModel model_;
  std::vector<StageTime> times_;
};

/// The oracle and the CPU backend: Eigen, float, the order of operations of VLFeat.
class CpuFisherEncoder : public FisherEncoder {
 public:
  explicit CpuFisherEncoder(EncodingModel model);
  RowMatrixF project(const cv::Mat& descriptors) override;
  RowMatrixF encodeBatch(const std::vector<cv::Mat>& sets) override;
  std::string name() const override { return "cpu (Eigen)"; }

  /// The Fisher vector of already projected descriptors (n x D).
  Eigen::VectorXf encodeProjected(const Eigen::Ref<const RowMatrixF>& projected) const;
};

/// Work shape of VulkanFisherEncoder, chosen per device (forDevice).
struct EncoderShape {
  /// Descriptors per invocation of shaders/encode/pca_project.comp and gmm_posteriors.comp,
  /// kept in registers: each PCA row and GMM mean loaded serves this many. CPU drivers want
  /// several (their loads are gathers), GPUs one (registers limit their occupancy).
  uint32_t rows_per_invocation = 1;
  /// Components per invocation of shaders/encode/fisher_accumulate.comp (divides K): each
  /// projected descriptor loaded serves this many.
  uint32_t components_per_invocation = 1;
  /// Invocations per workgroup of the kernels.
  uint32_t workgroup = 64;
  /// Largest storage-buffer range bound at once (0 = the device's maxStorageBufferRange):
  /// batches are cut into chunks that fit. Tests set it small to exercise the chunking.
  uint64_t max_binding_bytes = 0;

  /// The shape for a device and a GMM of `components` (components_per_invocation must divide
  /// it: the device's choice is lowered to a divisor).
  static EncoderShape forDevice(const DeviceInfo& device, int components);
  void check() const;
};

/// PCA projection, GMM posteriors, Fisher statistics with the signed square root, and the L2
/// normalisation (one workgroup per image): four kernels (shaders/encode/) for a whole batch in
/// one submission per chunk.
/// Buffers are reused across calls and grown on demand. Not thread-safe.
class VulkanFisherEncoder : public FisherEncoder {
 public:
  VulkanFisherEncoder(Context& context, EncodingModel model);
  VulkanFisherEncoder(Context& context, EncodingModel model, const EncoderShape& shape);

  RowMatrixF project(const cv::Mat& descriptors) override;
  RowMatrixF encodeBatch(const std::vector<cv::Mat>& sets) override;
  std::string name() const override { return "vulkan (" + context_.device().name + ")"; }
  const EncoderShape& shape() const { return shape_; }

 private:
  struct Chunk {
    size_t first_set = 0, sets = 0;
    uint64_t first_row = 0, rows = 0;
  };
  // Runs the kernels over one chunk; `fisher` false stops after the projection.
  void run(const std::vector<cv::Mat>& sets, const Chunk& chunk, bool fisher);

  Context& context_;
  EncoderShape shape_;
  int dims_padded_ = 0;  // D rounded up to a multiple of 4 (vec4 loads)
  std::shared_ptr<const Kernel> project_, posteriors_kernel_, accumulate_, normalize_;
  Sequence sequence_;
  Buffer pca_, gmm_, gmm_scalars_;                                   // the model, uploaded once
  Buffer descriptors_, projected_, posteriors_, segments_, fisher_;  // per call, grown on demand
};

}  // namespace jaguar
