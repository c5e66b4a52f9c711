#include <gtest/gtest.h>

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <set>
#include <utility>
#include <vector>

extern "C" {
#include <vl/generic.h>
#include <vl/gmm.h>
}

#include "index_builder/training.hpp"
#include "pipeline/matcher.hpp"

namespace jaguar {
namespace {

// ---------------------------------------------------------------------------------------
// Generated data

// A random rotation: Q of the QR decomposition of a Gaussian matrix, columns' signs fixed by
// R's diagonal so that it is uniformly distributed (and deterministic per seed).
Eigen::MatrixXd randomRotation(int d, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd a(d, d);
  for (Eigen::Index i = 0; i < a.size(); ++i) a.data()[i] = normal(rng);
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  Eigen::MatrixXd q = qr.householderQ();
  const Eigen::MatrixXd r = qr.matrixQR();
  for (int c = 0; c < d; ++c)
    if (r(c, c) < 0) q.col(c) = -q.col(c);
  return q;
}

struct Mixture {
  Eigen::VectorXd weights;
  Eigen::MatrixXd means, sigmas;  // K x D; sigmas are standard deviations

  Gmm asGmm() const { return {weights.cast<float>(), means.cast<float>(), sigmas.cwiseAbs2().cast<float>()}; }
};

// K components in D dims with means at least 12 (largest) sigmas apart, standard deviations
// 0.5..2 per component and dim, and weights 1..K (normalised).
Mixture knownMixture(int k_count, int d, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> position(-30, 30), sigma(0.5, 2.0);
  Mixture m;
  m.weights = Eigen::VectorXd::LinSpaced(k_count, 1, k_count);
  m.weights /= m.weights.sum();
  m.means.resize(k_count, d);
  m.sigmas.resize(k_count, d);
  for (int k = 0; k < k_count; ++k) {
    for (bool far_enough = false; !far_enough;) {
      for (int j = 0; j < d; ++j) m.means(k, j) = position(rng);
      far_enough = true;
      for (int other = 0; other < k; ++other)
        far_enough &= (m.means.row(k) - m.means.row(other)).norm() > 12 * 2.0;
    }
    for (int j = 0; j < d; ++j) m.sigmas(k, j) = sigma(rng);
  }
  return m;
}

RowMatrixF sampleMixture(const Mixture& m, int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::discrete_distribution<int> pick(m.weights.data(), m.weights.data() + m.weights.size());
  std::normal_distribution<double> normal;
  RowMatrixF x(n, m.means.cols());
  for (int i = 0; i < n; ++i) {
    const int k = pick(rng);
    for (Eigen::Index j = 0; j < x.cols(); ++j) x(i, j) = float(m.means(k, j) + m.sigmas(k, j) * normal(rng));
  }
  return x;
}

// Descriptor matrices whose rows are all distinct: column 0 holds the image, column 1 the row
// (both exact in float), the rest random.
std::vector<cv::Mat> labelledImages(int images, int rows_each) {
  std::vector<cv::Mat> out;
  cv::RNG rng(5);
  for (int i = 0; i < images; ++i) {
    cv::Mat m(rows_each, kDescriptorLength, CV_32F);
    rng.fill(m, cv::RNG::UNIFORM, 0, 255);
    for (int r = 0; r < rows_each; ++r) {
      m.at<float>(r, 0) = float(i);
      m.at<float>(r, 1) = float(r);
    }
    out.push_back(m);
  }
  return out;
}

RowMatrixF concatenate(const std::vector<cv::Mat>& images) {
  std::vector<float> values;
  for (const cv::Mat& m : images) {
    if (m.empty()) continue;
    cv::Mat f;
    m.convertTo(f, CV_32F);
    values.insert(values.end(), f.ptr<float>(), f.ptr<float>() + f.total());
  }
  return Eigen::Map<RowMatrixF>(values.data(), Eigen::Index(values.size() / kDescriptorLength),
                                kDescriptorLength);
}

// ---------------------------------------------------------------------------------------
// sampleDescriptors

TEST(SampleDescriptors, DrawsDistinctRowsUpToTheCapDeterministically) {
  const auto images = labelledImages(10, 300);
  const RowMatrixF a = sampleDescriptors(images, 1000, 1);
  ASSERT_EQ(a.rows(), 1000);
  ASSERT_EQ(a.cols(), kDescriptorLength);
  std::set<std::pair<int, int>> seen;
  std::vector<int> per_image(images.size());
  for (Eigen::Index r = 0; r < a.rows(); ++r) {
    const int image = int(a(r, 0)), row = int(a(r, 1));
    ASSERT_TRUE(image >= 0 && image < 10 && row >= 0 && row < 300);
    EXPECT_TRUE(seen.insert({image, row}).second) << "row drawn twice: image " << image << " row " << row;
    for (int c = 0; c < kDescriptorLength; ++c) ASSERT_EQ(a(r, c), images[image].at<float>(row, c));
    ++per_image[image];
  }
  // Uniform over all rows together: 100 expected per image, a standard deviation of about 8.
  for (int count : per_image) EXPECT_TRUE(count > 60 && count < 140) << count;
  EXPECT_EQ(sampleDescriptors(images, 1000, 1), a);
  EXPECT_NE(sampleDescriptors(images, 1000, 2), a);
  EXPECT_EQ(sampleDescriptors(images, 0, 1).rows(), 0);
}

TEST(SampleDescriptors, TakesAllRowsWhenFewerThanTheCapFromBytesFloatsAndEmptyImages) {
  cv::Mat bytes(40, kDescriptorLength, CV_8U), floats(25, kDescriptorLength, CV_32F);
  cv::RNG rng(9);
  rng.fill(bytes, cv::RNG::UNIFORM, 0, 256);
  rng.fill(floats, cv::RNG::UNIFORM, -3, 3);
  const std::vector<cv::Mat> images = {
      cv::Mat(), bytes, cv::Mat(0, kDescriptorLength, CV_8U), floats, bytes.rowRange(5, 10), cv::Mat()};
  const RowMatrixF all = concatenate(images);
  ASSERT_EQ(all.rows(), 70);
  EXPECT_EQ(sampleDescriptors(images, 70, 3), all);
  EXPECT_EQ(sampleDescriptors(images, 1'000'000, 4), all);
  EXPECT_EQ(sampleDescriptors({}, 10, 1).rows(), 0);
  EXPECT_EQ(sampleDescriptors({cv::Mat(), cv::Mat()}, 10, 1).rows(), 0);
  // Bytes keep their values as floats, in input order, whatever rows are drawn.
  const RowMatrixF some = sampleDescriptors({bytes}, 10, 5);
  Eigen::Index at = 0;
  for (int r = 0; r < bytes.rows && at < some.rows(); ++r)
    if (some(at, 0) == float(bytes.at<uint8_t>(r, 0)) && some(at, 1) == float(bytes.at<uint8_t>(r, 1))) ++at;
  EXPECT_EQ(at, 10);
}

TEST(SampleDescriptors, RejectsOtherShapesAndNonFiniteValues) {
  EXPECT_THROW(sampleDescriptors({cv::Mat(3, 64, CV_32F, 0.0f)}, 10, 1), std::invalid_argument);
  EXPECT_THROW(sampleDescriptors({cv::Mat(3, kDescriptorLength, CV_64F, 0.0)}, 10, 1), std::invalid_argument);
  EXPECT_THROW(sampleDescriptors({cv::Mat(3, kDescriptorLength, CV_8UC2)}, 10, 1), std::invalid_argument);
  cv::Mat nan(3, kDescriptorLength, CV_32F, 1.0f);
  nan.at<float>(1, 7) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(sampleDescriptors({nan}, 10, 1), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------
// trainPca

TEST(TrainPca, RecoversThePrincipalAxesOfAnAnisotropicGaussian) {
  constexpr int kDims = 12, kRows = 20000, kOut = 6;
  const Eigen::VectorXd variances =
      (Eigen::VectorXd(kDims) << 100, 64, 36, 25, 16, 9, 4, 2.25, 1, 0.49, 0.25, 0.09).finished();
  const Eigen::MatrixXd rotation = randomRotation(kDims, 11);  // columns: the axes
  const Eigen::VectorXd mean = Eigen::VectorXd::LinSpaced(kDims, -20, 35);
  std::mt19937_64 rng(12);
  std::normal_distribution<double> normal;
  RowMatrixF x(kRows, kDims);
  for (int i = 0; i < kRows; ++i) {
    Eigen::VectorXd z(kDims);
    for (int j = 0; j < kDims; ++j) z[j] = std::sqrt(variances[j]) * normal(rng);
    x.row(i) = (mean + rotation * z).cast<float>().transpose();
  }

  const Pca pca = trainPca(x, kOut);
  ASSERT_NO_THROW(pca.check());
  ASSERT_EQ(pca.inputDims(), kDims);
  ASSERT_EQ(pca.outputDims(), kOut);
  // The mean's standard error is at most 10 / sqrt(20000) = 0.07 per dim.
  EXPECT_LT((pca.mean.cast<double>() - mean).cwiseAbs().maxCoeff(), 0.3);
  const Eigen::MatrixXd gram = (pca.components * pca.components.transpose()).cast<double>();
  EXPECT_LT((gram - Eigen::MatrixXd::Identity(kOut, kOut)).cwiseAbs().maxCoeff(), 1e-5);
  for (int r = 0; r < kOut; ++r) {
    // A variance estimate's relative standard error is sqrt(2 / n) = 1%.
    EXPECT_NEAR(pca.eigenvalues[r] / variances[r], 1.0, 0.04) << "component " << r;
    if (r > 0) {
      EXPECT_GE(pca.eigenvalues[r - 1], pca.eigenvalues[r]);
    }
    const Eigen::VectorXd axis = pca.components.row(r).transpose().cast<double>();
    EXPECT_GT(std::abs(axis.dot(rotation.col(r))), 0.99) << "component " << r;
    Eigen::Index largest = 0;
    pca.components.row(r).cwiseAbs().maxCoeff(&largest);
    EXPECT_GT(pca.components(r, largest), 0) << "sign convention, component " << r;
  }
  // The eigenvalues are the variances of the projections (n - 1 normalisation).
  const RowMatrixF y = pca.project(x);
  for (int r = 0; r < kOut; ++r) {
    const Eigen::ArrayXd col = y.col(r).cast<double>().array();
    const double var = (col - col.mean()).square().sum() / (kRows - 1);
    EXPECT_NEAR(var / pca.eigenvalues[r], 1.0, 1e-4) << "component " << r;
    EXPECT_NEAR(col.mean(), 0.0, 1e-3);
  }
  // All dims: the full rotation, and the same leading components.
  const Pca full = trainPca(x, kDims);
  EXPECT_EQ(full.outputDims(), kDims);
  EXPECT_TRUE(full.components.topRows(kOut).isApprox(pca.components, 1e-6f));
}

TEST(TrainPca, RejectsTooFewSamplesBadDimsAndNonFiniteValues) {
  const RowMatrixF x = RowMatrixF::Random(10, 4);
  EXPECT_NO_THROW(trainPca(x.topRows(2), 4));
  EXPECT_THROW(trainPca(x.topRows(1), 2), std::invalid_argument);
  EXPECT_THROW(trainPca(x, 0), std::invalid_argument);
  EXPECT_THROW(trainPca(x, 5), std::invalid_argument);
  RowMatrixF bad = x;
  bad(3, 2) = std::numeric_limits<float>::infinity();
  EXPECT_THROW(trainPca(bad, 2), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------
// trainGmm

// For each true component, the learned one with the nearest mean; all different.
std::vector<int> matchComponents(const Mixture& truth, const Gmm& learned) {
  std::vector<int> match;
  for (Eigen::Index k = 0; k < truth.means.rows(); ++k) {
    Eigen::Index best = 0;
    (learned.means.cast<double>().rowwise() - truth.means.row(k)).rowwise().squaredNorm().minCoeff(&best);
    match.push_back(int(best));
  }
  return match;
}

TEST(TrainGmm, RecoversAKnownMixture) {
  constexpr int kComponents = 6, kDims = 8, kRows = 30000;
  const Mixture truth = knownMixture(kComponents, kDims, 21);
  const RowMatrixF x = sampleMixture(truth, kRows, 22);
  GmmTrainingOptions options;
  options.components = kComponents;
  options.max_iterations = 300;
  const GmmTrainingResult r = trainGmm(x, options);
  ASSERT_NO_THROW(r.gmm.check());
  EXPECT_TRUE(r.converged);
  EXPECT_LT(r.iterations, options.max_iterations);
  EXPECT_NEAR(r.average_log_likelihood, r.gmm.averageLogLikelihood(x),
              1e-5 * std::abs(r.average_log_likelihood));
  // The maximum likelihood fit explains its training data at least as well as the truth.
  const double true_ll = truth.asGmm().averageLogLikelihood(x);
  EXPECT_GT(r.average_log_likelihood, true_ll - 1e-4 * std::abs(true_ll));
  EXPECT_LT(r.average_log_likelihood, true_ll + 1e-2 * std::abs(true_ll));

  const std::vector<int> match = matchComponents(truth, r.gmm);
  EXPECT_EQ(std::set<int>(match.begin(), match.end()).size(), size_t(kComponents)) << "two means on one mode";
  for (int k = 0; k < kComponents; ++k) {
    const int l = match[k];
    const double rows = kRows * truth.weights[k];
    // Standard errors: sigma / sqrt(rows) for a mean, sqrt(2 / rows) relative for a variance.
    for (int j = 0; j < kDims; ++j) {
      EXPECT_NEAR(r.gmm.means(l, j), truth.means(k, j), 5 * truth.sigmas(k, j) / std::sqrt(rows))
          << "component " << k << " dim " << j;
      EXPECT_NEAR(r.gmm.variances(l, j) / std::pow(truth.sigmas(k, j), 2), 1.0, 5 * std::sqrt(2 / rows))
          << "component " << k << " dim " << j;
    }
    EXPECT_NEAR(r.gmm.weights[l], truth.weights[k], 0.01) << "component " << k;
  }
}

// VLFeat's GMM on the same data, initialised with random rows (VlGMMRand: on these mixtures its
// k-means initialisation ends in a worse local optimum, two means on one mode, LL -16.06
// where the optimum is -13.64).
struct VlResult {
  Gmm gmm;
  double log_likelihood = 0;  // what vl_gmm_cluster returns
};

VlResult vlfeatGmm(const RowMatrixF& x, int k_count, int max_iterations) {
  vl_set_num_threads(1);
  VlGMM* gmm = vl_gmm_new(VL_TYPE_FLOAT, vl_size(x.cols()), vl_size(k_count));
  vl_gmm_set_initialization(gmm, VlGMMRand);
  vl_gmm_set_max_num_iterations(gmm, vl_size(max_iterations));
  VlResult r;
  r.log_likelihood = vl_gmm_cluster(gmm, x.data(), vl_size(x.rows()));
  const auto* means = static_cast<const float*>(vl_gmm_get_means(gmm));
  const auto* covariances = static_cast<const float*>(vl_gmm_get_covariances(gmm));
  const auto* priors = static_cast<const float*>(vl_gmm_get_priors(gmm));
  r.gmm.means = Eigen::Map<const RowMatrixF>(means, k_count, x.cols());
  r.gmm.variances = Eigen::Map<const RowMatrixF>(covariances, k_count, x.cols());
  r.gmm.weights = Eigen::Map<const Eigen::VectorXf>(priors, k_count);
  vl_gmm_delete(gmm);
  return r;
}

TEST(TrainGmm, MatchesVlFeat) {
  constexpr int kComponents = 6, kDims = 8, kRows = 30000;
  const RowMatrixF x = sampleMixture(knownMixture(kComponents, kDims, 31), kRows, 32);
  GmmTrainingOptions options;
  options.components = kComponents;
  options.max_iterations = 300;
  const GmmTrainingResult ours = trainGmm(x, options);
  const VlResult vl = vlfeatGmm(x, kComponents, 300);
  ASSERT_NO_THROW(vl.gmm.check());
  const double vl_ll = vl.gmm.averageLogLikelihood(x);
  // vl_gmm_cluster (0.9.21) returns the total over rows, normalised as ours, from the E-step
  // before its last M-step (a converged one: a change under 1e-5 relative).
  const double vl_own = vl.log_likelihood / kRows;
  std::printf("average log-likelihood: ours %.7f, VLFeat's model %.7f, VLFeat's own %.7f\n",
              ours.average_log_likelihood, vl_ll, vl_own);
  EXPECT_NEAR(vl_own, vl_ll, 1e-4 * std::abs(vl_ll)) << "Gmm::posteriors disagrees with VLFeat";
  EXPECT_NEAR(ours.average_log_likelihood, vl_ll, 1e-2 * std::abs(vl_ll));
  // A well separated mixture: both find the same optimum, up to the order of the components.
  EXPECT_NEAR(ours.average_log_likelihood, vl_ll, 1e-4 * std::abs(vl_ll));
  for (int k = 0; k < kComponents; ++k) {
    Eigen::Index l = 0;
    (ours.gmm.means.rowwise() - vl.gmm.means.row(k)).rowwise().squaredNorm().minCoeff(&l);
    EXPECT_LT((ours.gmm.means.row(l) - vl.gmm.means.row(k)).cwiseAbs().maxCoeff(), 1e-2) << "component " << k;
    EXPECT_LT((ours.gmm.variances.row(l).array() / vl.gmm.variances.row(k).array() - 1).abs().maxCoeff(),
              1e-2)
        << "component " << k;
    EXPECT_NEAR(ours.gmm.weights[l], vl.gmm.weights[k], 1e-3) << "component " << k;
  }
}

TEST(TrainGmm, IsUnaffectedByAnOffsetOfTheData) {
  // Second moments summed about the origin would cancel with means at 1000 and sigmas of 0.5..2.
  constexpr int kComponents = 4, kDims = 8;
  const RowMatrixF x = sampleMixture(knownMixture(kComponents, kDims, 91), 20000, 92);
  const RowMatrixF moved = x.array() + 1000.0f;
  GmmTrainingOptions options;
  options.components = kComponents;
  const GmmTrainingResult a = trainGmm(x, options), b = trainGmm(moved, options);
  EXPECT_NEAR(a.average_log_likelihood, b.average_log_likelihood, 1e-4 * std::abs(a.average_log_likelihood));
  const RowMatrixF back = b.gmm.means.array() - 1000.0f;
  for (int k = 0; k < kComponents; ++k) {
    Eigen::Index l = 0;
    (back.rowwise() - a.gmm.means.row(k)).rowwise().squaredNorm().minCoeff(&l);
    // Float data at 1000 are rounded to 6e-5 already.
    EXPECT_LT((back.row(l) - a.gmm.means.row(k)).cwiseAbs().maxCoeff(), 5e-4);
    EXPECT_LT((b.gmm.variances.row(l).array() / a.gmm.variances.row(k).array() - 1).abs().maxCoeff(), 5e-4);
    EXPECT_NEAR(b.gmm.weights[l], a.gmm.weights[k], 1e-5);
  }
}

TEST(TrainGmm, IsDeterministicAndIndependentOfTheThreadCount) {
  const RowMatrixF x = sampleMixture(knownMixture(5, 6, 41), 20000, 42);
  GmmTrainingOptions options;
  options.components = 8;  // more than the modes: a less trivial optimum
  options.max_iterations = 40;
  options.seed = 7;
  options.threads = 1;
  const GmmTrainingResult one = trainGmm(x, options);
  const GmmTrainingResult again = trainGmm(x, options);
  options.threads = 2;
  const GmmTrainingResult two = trainGmm(x, options);
  options.threads = 5;
  const GmmTrainingResult five = trainGmm(x, options);
  for (const GmmTrainingResult* r : {&again, &two, &five}) {
    // Rows are cut into the same parts whatever the thread count, and their sums added in
    // order: the results are identical, not just close.
    EXPECT_EQ(r->gmm.weights, one.gmm.weights);
    EXPECT_EQ(r->gmm.means, one.gmm.means);
    EXPECT_EQ(r->gmm.variances, one.gmm.variances);
    EXPECT_EQ(r->average_log_likelihood, one.average_log_likelihood);
    EXPECT_EQ(r->iterations, one.iterations);
  }
  options.seed = 8;
  EXPECT_NE(trainGmm(x, options).gmm.means, one.gmm.means);
}

TEST(TrainGmm, ReportsProgressAndStopsAtMaxIterations) {
  const RowMatrixF x = sampleMixture(knownMixture(4, 5, 51), 5000, 52);
  GmmTrainingOptions options;
  options.components = 4;
  options.max_iterations = 5;
  options.tolerance = 0;
  std::vector<std::pair<int, double>> calls;
  options.progress = [&](int it, double ll) { calls.emplace_back(it, ll); };
  const GmmTrainingResult r = trainGmm(x, options);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.iterations, 5);
  ASSERT_EQ(calls.size(), 5u);
  for (size_t i = 0; i < calls.size(); ++i) {
    EXPECT_EQ(calls[i].first, int(i) + 1);
    if (i > 0) {
      EXPECT_GE(calls[i].second, calls[i - 1].second - 1e-6 * std::abs(calls[i].second)) << "EM went down";
    }
  }
  EXPECT_EQ(calls.back().second, r.average_log_likelihood);
}

TEST(TrainGmm, GivesAValidModelForDegenerateData) {
  // Three distinct rows for five components, and a dimension without variance.
  RowMatrixF x(600, 4);
  for (int i = 0; i < 600; ++i) x.row(i) << float(i % 3), float(i % 3) * 2, 7, -float(i % 3);
  GmmTrainingOptions options;
  options.components = 5;
  options.max_iterations = 20;
  const GmmTrainingResult r = trainGmm(x, options);
  EXPECT_NO_THROW(r.gmm.check());
  EXPECT_TRUE(std::isfinite(r.average_log_likelihood));
  EXPECT_THROW(trainGmm(RowMatrixF::Constant(100, 3, 2.0f), options), std::invalid_argument);
}

TEST(TrainGmm, RejectsBadOptionsAndTooLittleData) {
  EXPECT_NO_THROW(GmmTrainingOptions().check());
  const auto bad = [](auto change) {
    GmmTrainingOptions o;
    change(o);
    return o;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (const GmmTrainingOptions& o :
       {bad([](auto& o) { o.components = 0; }), bad([](auto& o) { o.components = 70000; }),
        bad([](auto& o) { o.max_iterations = 0; }), bad([](auto& o) { o.tolerance = -1e-3; }),
        bad([&](auto& o) { o.tolerance = nan; }), bad([&](auto& o) { o.tolerance = inf; }),
        bad([](auto& o) { o.variance_floor = 0; }), bad([](auto& o) { o.variance_floor = 1.5; }),
        bad([&](auto& o) { o.variance_floor = nan; }), bad([](auto& o) { o.threads = -1; })}) {
    EXPECT_THROW(o.check(), std::invalid_argument);
    EXPECT_THROW(trainGmm(RowMatrixF::Random(100, 3), o), std::invalid_argument);
  }
  GmmTrainingOptions o;
  o.components = 4;
  EXPECT_THROW(trainGmm(RowMatrixF::Random(3, 2), o), std::invalid_argument);
  EXPECT_NO_THROW(trainGmm(RowMatrixF::Random(4, 2), o));
  RowMatrixF nan_data = RowMatrixF::Random(50, 2);
  nan_data(10, 1) = float(nan);
  EXPECT_THROW(trainGmm(nan_data, o), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------
// trainEncodingModel

std::vector<cv::Mat> randomByteDescriptors(int images, int rows_each, uint64_t seed) {
  std::vector<cv::Mat> out;
  cv::RNG rng(seed);
  for (int i = 0; i < images; ++i) {
    cv::Mat m(rows_each, kDescriptorLength, CV_8U);
    rng.fill(m, cv::RNG::UNIFORM, 0, 256);
    out.push_back(m);
  }
  return out;
}

void expectSameModel(const EncodingModel& a, const EncodingModel& b) {
  EXPECT_EQ(a.features, b.features);
  EXPECT_EQ(a.pca.mean, b.pca.mean);
  EXPECT_EQ(a.pca.components, b.pca.components);
  EXPECT_EQ(a.pca.eigenvalues, b.pca.eigenvalues);
  EXPECT_EQ(a.gmm.weights, b.gmm.weights);
  EXPECT_EQ(a.gmm.means, b.gmm.means);
  EXPECT_EQ(a.gmm.variances, b.gmm.variances);
}

TEST(TrainEncodingModel, TrainsAModelThatChecksRecordsItsFeaturesAndRoundTrips) {
  const auto images = randomByteDescriptors(30, 200, 61);
  FeatureSettings features{"opencv-sift", {}};
  features.sift.max_features = 500;
  EncodingTrainingOptions options;
  options.pca_dims = 16;
  options.max_samples = 4000;
  options.gmm.components = 4;
  options.gmm.max_iterations = 50;
  const EncodingModel model = trainEncodingModel(images, features, options);
  ASSERT_NO_THROW(model.check());
  EXPECT_EQ(model.features, features);
  EXPECT_EQ(model.pca.inputDims(), kDescriptorLength);
  EXPECT_EQ(model.pca.outputDims(), 16);
  EXPECT_EQ(model.gmm.components(), 4);
  EXPECT_EQ(model.fisherDims(), 2 * 4 * 16);

  // The same steps by hand give the same model.
  const RowMatrixF samples = sampleDescriptors(images, options.max_samples, options.seed);
  const Pca pca = trainPca(samples, options.pca_dims);
  const Gmm gmm = trainGmm(pca.project(samples), options.gmm).gmm;
  expectSameModel(model, {features, pca, gmm});

  const std::vector<uint8_t> bytes = model.serialize();
  expectSameModel(EncodingModel::deserialize(bytes), model);
  EXPECT_THROW(EncodingModel::deserialize(std::span(bytes).first(bytes.size() - 1)), std::runtime_error);
  EXPECT_THROW(EncodingModel::deserialize(std::span(bytes).first(bytes.size() / 2)), std::runtime_error);
  EXPECT_THROW(EncodingModel::deserialize({}), std::runtime_error);
  std::vector<uint8_t> bad_magic = bytes;
  bad_magic[2] ^= 0x20;
  EXPECT_THROW(EncodingModel::deserialize(bad_magic), std::runtime_error);
}

TEST(TrainEncodingModel, RejectsTooFewDescriptorsAndBadOptions) {
  const FeatureSettings features{"opencv-sift", {}};
  EncodingTrainingOptions options;
  options.pca_dims = 8;
  options.gmm.components = 4;
  // Three descriptors in all (and an empty image) for four components.
  const std::vector<cv::Mat> few = {cv::Mat(2, kDescriptorLength, CV_8U, cv::Scalar(1)), cv::Mat(),
                                    cv::Mat(1, kDescriptorLength, CV_8U, cv::Scalar(2))};
  EXPECT_THROW(trainEncodingModel(few, features, options), std::invalid_argument);
  EXPECT_THROW(trainEncodingModel({}, features, options), std::invalid_argument);

  const auto images = randomByteDescriptors(4, 50, 71);
  for (int dims : {0, kDescriptorLength + 1}) {
    EncodingTrainingOptions o = options;
    o.pca_dims = dims;
    EXPECT_THROW(trainEncodingModel(images, features, o), std::invalid_argument) << dims;
  }
  EncodingTrainingOptions o = options;
  o.max_samples = 3;
  EXPECT_THROW(trainEncodingModel(images, features, o), std::invalid_argument);
  o = options;
  o.gmm.tolerance = -1;
  EXPECT_THROW(trainEncodingModel(images, features, o), std::invalid_argument);
  FeatureSettings bad_features = features;
  bad_features.sift.sigma = 0;
  EXPECT_THROW(trainEncodingModel(images, bad_features, options), std::invalid_argument);
}

}  // namespace
}  // namespace jaguar
