#include <gtest/gtest.h>

extern "C" {
#include <vl/fisher.h>
}

#include <Eigen/QR>
#include <cmath>
#include <random>

#include "pipeline/encoding.hpp"
#include "pipeline/matcher.hpp"
#include "runtime/error.hpp"
#include "tests/support/descriptors.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class VulkanEncoderTest : public test::VulkanTest {};

using test::randomDescriptors;

Eigen::Map<const RowMatrixF> asMatrix(const cv::Mat& m) { return {m.ptr<float>(), m.rows, m.cols}; }

// A model on the scale of random descriptors: orthonormal PCA rows (QR of a random matrix),
// GMM means at the projections of random descriptors, variances around the projected data's
// (so posteriors are soft, not one-hot), random weights. `tiny_weight`: component 1 gets a
// weight under Gmm::kMinWeight, which encoding must skip.
EncodingModel randomModel(int dims, int components, uint64_t seed, bool tiny_weight = false) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal;
  std::uniform_real_distribution<float> uniform(0.5f, 1.5f);
  EncodingModel m;
  m.features = {"opencv-sift", SiftOptions{}};
  Eigen::MatrixXf g(kDescriptorLength, kDescriptorLength);
  for (Eigen::Index i = 0; i < g.size(); ++i) g.data()[i] = normal(rng);
  const Eigen::MatrixXf q = Eigen::HouseholderQR<Eigen::MatrixXf>(g).householderQ();
  m.pca.components = q.leftCols(dims).transpose();
  m.pca.mean = Eigen::VectorXf::Constant(kDescriptorLength, 127.5f);
  m.pca.eigenvalues = Eigen::VectorXf::Constant(dims, 1.0f);

  // A seed range of its own, so no test descriptor is a GMM mean (diff 0 and the square
  // root's infinite slope at 0 would turn rounding into large differences).
  const cv::Mat sample = randomDescriptors(2000, seed + 1'000'000);
  const RowMatrixF y = m.pca.project(asMatrix(sample));
  const Eigen::RowVectorXf var = (y.rowwise() - y.colwise().mean()).array().square().colwise().mean();
  m.gmm.means.resize(components, dims);
  m.gmm.variances.resize(components, dims);
  m.gmm.weights.resize(components);
  for (int k = 0; k < components; ++k) {
    m.gmm.means.row(k) = y.row(k * 7);
    for (int d = 0; d < dims; ++d) m.gmm.variances(k, d) = var[d] * uniform(rng);
    m.gmm.weights[k] = uniform(rng);
  }
  if (tiny_weight) m.gmm.weights[1] = 0;
  m.gmm.weights /= m.gmm.weights.sum();
  if (tiny_weight) m.gmm.weights[1] = 1e-7f;
  return m;
}

double relativeError(const Eigen::Ref<const RowMatrixF>& got, const Eigen::Ref<const RowMatrixF>& want) {
  const double scale = std::max<double>(want.norm(), 1e-30);
  return double((got - want).norm()) / scale;
}

// VLFeat's improved Fisher vector of already projected descriptors.
Eigen::VectorXf vlfeatFisher(const EncodingModel& m, const RowMatrixF& y) {
  const int k = m.gmm.components(), d = m.gmm.dims();
  Eigen::VectorXf fv(2 * k * d);
  // VLFeat's means and covariances: D values per component, one component after another,
  // which is our row-major K x D.
  vl_fisher_encode(fv.data(), VL_TYPE_FLOAT, m.gmm.means.data(), d, k, m.gmm.variances.data(),
                   m.gmm.weights.data(), y.data(), y.rows(), VL_FISHER_FLAG_IMPROVED);
  return fv;
}

TEST(CpuFisherEncoder, MatchesVlfeatFisherEncode) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    const EncodingModel model = randomModel(82, 32, seed);
    CpuFisherEncoder cpu(model);
    for (int rows : {1, 2, 50, 1000}) {
      const cv::Mat x = randomDescriptors(rows, seed * 100 + rows);
      const RowMatrixF y = cpu.project(x);
      const Eigen::VectorXf ours = cpu.encodeProjected(y), vl = vlfeatFisher(model, y);
      EXPECT_LT(relativeError(ours.transpose(), vl.transpose()), 1e-4)
          << "seed " << seed << ", rows " << rows;
      EXPECT_NEAR(ours.norm(), 1.0f, 1e-5f);
    }
  }
}

TEST(CpuFisherEncoder, SkipsComponentsOfNegligibleWeightAsVlfeat) {
  const EncodingModel model = randomModel(16, 4, 7, /*tiny_weight=*/true);
  CpuFisherEncoder cpu(model);
  const cv::Mat x = randomDescriptors(300, 8);
  const RowMatrixF y = cpu.project(x);
  const Eigen::VectorXf ours = cpu.encodeProjected(y), vl = vlfeatFisher(model, y);
  EXPECT_LT(relativeError(ours.transpose(), vl.transpose()), 1e-4);
  // Component 1's mean and variance blocks stay zero.
  EXPECT_EQ(ours.segment(1 * 16, 16).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ(ours.segment(4 * 16 + 1 * 16, 16).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_GT(ours.segment(0, 16).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(CpuFisherEncoder, ZeroDescriptorsGiveTheZeroVectorAndOneAUnitVector) {
  const EncodingModel model = randomModel(82, 32, 11);
  CpuFisherEncoder cpu(model);
  const std::vector<float> none = cpu.encode(cv::Mat());
  ASSERT_EQ(none.size(), size_t(model.fisherDims()));
  for (float v : none) ASSERT_EQ(v, 0.0f);
  const std::vector<float> one = cpu.encode(randomDescriptors(1, 12));
  double n2 = 0;
  for (float v : one) {
    ASSERT_TRUE(std::isfinite(v));
    n2 += double(v) * v;
  }
  EXPECT_NEAR(n2, 1.0, 1e-5);
  // VLFeat agrees on zero descriptors too.
  const Eigen::VectorXf vl = vlfeatFisher(model, RowMatrixF(0, 82));
  EXPECT_EQ(vl.cwiseAbs().maxCoeff(), 0.0f);
}

TEST(Gmm, PosteriorsSumToOneAndAreStableFarFromEveryComponent) {
  const EncodingModel model = randomModel(16, 4, 21);
  RowMatrixF y = model.pca.project(asMatrix(randomDescriptors(20, 22)));
  y.row(3).setConstant(1e4f);  // every density underflows: log-sum-exp must still work
  RowMatrixF p;
  const double ll = model.gmm.posteriors(y, p);
  EXPECT_TRUE(std::isfinite(ll));
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    EXPECT_TRUE(p.row(i).allFinite());
    EXPECT_NEAR(p.row(i).sum(), 1.0f, 1e-5f);
  }
}

TEST(EncodingModel, CompatibilityIsCheckedNeverSilent) {
  FeatureSettings opencv{"opencv-sift", SiftOptions{}}, vulkan{"vulkan-sift", SiftOptions{}};
  EXPECT_NO_THROW(requireCompatible(opencv, opencv, ExtractorPolicy::RequireSame));
  EXPECT_THROW(requireCompatible(opencv, vulkan, ExtractorPolicy::RequireSame), std::invalid_argument);
  EXPECT_NO_THROW(requireCompatible(opencv, vulkan, ExtractorPolicy::AllowOther));
  FeatureSettings other = opencv;
  other.sift.upsample = false;
  EXPECT_THROW(requireCompatible(opencv, other, ExtractorPolicy::AllowOther), std::invalid_argument);
  try {
    requireCompatible(opencv, vulkan, ExtractorPolicy::RequireSame);
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("vulkan-sift"), std::string::npos) << e.what();
  }
}

TEST(EncodingModel, RejectsInconsistentShapes) {
  EncodingModel model = randomModel(16, 4, 31);
  EXPECT_NO_THROW(model.check());
  model.gmm.means.conservativeResize(4, 15);
  EXPECT_THROW(model.check(), std::invalid_argument);
  EncodingModel negative = randomModel(16, 4, 32);
  negative.gmm.variances(0, 0) = -1;
  EXPECT_THROW(negative.check(), std::invalid_argument);
  EXPECT_THROW(CpuFisherEncoder{negative}, std::invalid_argument);
}

// ---------------------------------------------------------------------------------------
// Vulkan vs CPU

std::vector<EncoderShape> shapesToTry() {
  EncoderShape gpu;  // the GPU default
  EncoderShape cpu = EncoderShape::forDevice(test::VulkanTest::context().device(), 32);
  EncoderShape odd;
  odd.rows_per_invocation = 3;  // does not divide the row counts below
  odd.components_per_invocation = 4;
  odd.workgroup = 16;
  return {gpu, cpu, odd};
}

TEST_F(VulkanEncoderTest, PcaProjectionMatchesEigen) {
  uint64_t seed = 40;
  for (const EncoderShape& shape : shapesToTry()) {
    const EncodingModel model = randomModel(82, 32, ++seed);
    VulkanFisherEncoder gpu(context(), model, shape);
    for (int rows : {1, 7, 1000, 1501}) {
      const cv::Mat x = randomDescriptors(rows, ++seed);
      const RowMatrixF want = model.pca.project(asMatrix(x));
      const RowMatrixF got = gpu.project(x);
      ASSERT_EQ(got.rows(), rows);
      ASSERT_EQ(got.cols(), 82);
      EXPECT_LT(relativeError(got, want), 1e-5)
          << "rows " << rows << ", rows/invocation " << shape.rows_per_invocation;
    }
  }
}

TEST_F(VulkanEncoderTest, FisherVectorsMatchCpu) {
  uint64_t seed = 60;
  for (const EncoderShape& shape : shapesToTry()) {
    const EncodingModel model = randomModel(82, 32, ++seed);
    VulkanFisherEncoder gpu(context(), model, shape);
    CpuFisherEncoder cpu(model);
    for (int rows : {1, 2, 333, 1000}) {
      const cv::Mat x = randomDescriptors(rows, ++seed);
      const std::vector<float> got = gpu.encode(x), want = cpu.encode(x);
      ASSERT_EQ(got.size(), want.size());
      const Eigen::Map<const RowMatrixF> g(got.data(), 1, Eigen::Index(got.size()));
      const Eigen::Map<const RowMatrixF> w(want.data(), 1, Eigen::Index(want.size()));
      EXPECT_LT(relativeError(g, w), 1e-4)
          << "rows " << rows << ", components/invocation " << shape.components_per_invocation;
    }
  }
}

TEST_F(VulkanEncoderTest, SmallModelAndSkippedComponentMatchCpu) {
  const EncodingModel model = randomModel(13, 4, 80, /*tiny_weight=*/true);  // 13 dims: padded to 16
  EncoderShape shape = EncoderShape::forDevice(context().device(), model.gmm.components());
  shape.components_per_invocation = 2;
  VulkanFisherEncoder gpu(context(), model, shape);
  CpuFisherEncoder cpu(model);
  const cv::Mat x = randomDescriptors(400, 81);
  EXPECT_LT(relativeError(gpu.encodeBatch({x}), cpu.encodeBatch({x})), 1e-4);
  EXPECT_LT(relativeError(gpu.project(x), cpu.project(x)), 1e-5);
  // The device's default shape adapts to 4 components (its 8 per invocation would not divide).
  VulkanFisherEncoder defaults(context(), model);
  EXPECT_EQ(4 % defaults.shape().components_per_invocation, 0u);
  EXPECT_LT(relativeError(defaults.encodeBatch({x}), cpu.encodeBatch({x})), 1e-4);
}

TEST_F(VulkanEncoderTest, BatchesWithEmptyImagesAndChunksMatchCpu) {
  const EncodingModel model = randomModel(16, 8, 90);
  EncoderShape shape = EncoderShape::forDevice(context().device(), model.gmm.components());
  shape.max_binding_bytes = 64 * kDescriptorLength * sizeof(float);  // 64 descriptors per chunk
  VulkanFisherEncoder gpu(context(), model, shape);
  CpuFisherEncoder cpu(model);
  std::vector<cv::Mat> sets;
  uint64_t seed = 91;
  for (int rows : {10, 0, 64, 1, 33, 0, 40, 64, 5}) sets.push_back(randomDescriptors(rows, ++seed));
  const RowMatrixF got = gpu.encodeBatch(sets), want = cpu.encodeBatch(sets);
  ASSERT_EQ(got.rows(), Eigen::Index(sets.size()));
  for (size_t b = 0; b < sets.size(); ++b) {
    if (sets[b].rows == 0) {
      EXPECT_EQ(got.row(b).cwiseAbs().maxCoeff(), 0.0f) << "image " << b;
    } else {
      EXPECT_LT(relativeError(got.row(b), want.row(b)), 1e-4) << "image " << b;
    }
  }
  // An image larger than a chunk cannot be split: a clear error, not a wrong vector.
  EXPECT_THROW(gpu.encodeBatch({randomDescriptors(65, 99)}), DeviceLimitError);
}

TEST_F(VulkanEncoderTest, ZeroDescriptorsGiveTheZeroVectorAndBytesWork) {
  const EncodingModel model = randomModel(82, 32, 100);
  VulkanFisherEncoder gpu(context(), model);
  const std::vector<float> none = gpu.encode(cv::Mat());
  for (float v : none) ASSERT_EQ(v, 0.0f);
  // CV_8U descriptors (as the index stores them) encode like their float copies.
  const cv::Mat f = randomDescriptors(200, 101);
  cv::Mat bytes;
  f.convertTo(bytes, CV_8U);
  EXPECT_EQ(gpu.encode(bytes), gpu.encode(f));
  EXPECT_THROW(gpu.encode(cv::Mat(3, 64, CV_32F, cv::Scalar(0))), std::invalid_argument);
}

}  // namespace
}  // namespace jaguar
