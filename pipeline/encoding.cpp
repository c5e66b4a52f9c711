#include "pipeline/encoding.hpp"

#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "pipeline/byte_writer.hpp"
#include "pipeline/matcher.hpp"

namespace jaguar {
namespace {

bool allFinite(const auto& m) { return m.size() == 0 || m.allFinite(); }

// Posterior terms and component weights below this are skipped, as vl_fisher_encode does.
constexpr float kPosteriorFloor = 1e-6f;

}  // namespace

// ---------------------------------------------------------------------------------------
// Pca, Gmm

RowMatrixF Pca::project(const Eigen::Ref<const RowMatrixF>& x) const {
  if (x.cols() != inputDims())
    throw std::invalid_argument("Pca::project: rows of " + std::to_string(x.cols()) +
                                " values, the PCA takes " + std::to_string(inputDims()));
  return (x.rowwise() - mean.transpose()) * components.transpose();
}

void Pca::check() const {
  if (mean.size() == 0) throw std::invalid_argument("Pca: empty mean");
  if (components.rows() < 1 || components.cols() != mean.size())
    throw std::invalid_argument("Pca: components must be D x " + std::to_string(mean.size()) + ", got " +
                                std::to_string(components.rows()) + " x " +
                                std::to_string(components.cols()));
  if (components.rows() > components.cols())
    throw std::invalid_argument("Pca: more output dims (" + std::to_string(components.rows()) +
                                ") than input dims");
  if (eigenvalues.size() != components.rows())
    throw std::invalid_argument("Pca: one eigenvalue per component expected");
  if (!allFinite(mean) || !allFinite(components) || !allFinite(eigenvalues))
    throw std::invalid_argument("Pca: values are not all finite");
}

void Gmm::check() const {
  const int k = components();
  if (k < 1 || means.rows() != k || variances.rows() != k || means.cols() < 1 ||
      variances.cols() != means.cols())
    throw std::invalid_argument(
        "Gmm: weights (K), means (K x D) and variances (K x D) disagree: " + std::to_string(weights.size()) +
        ", " + std::to_string(means.rows()) + " x " + std::to_string(means.cols()) + ", " +
        std::to_string(variances.rows()) + " x " + std::to_string(variances.cols()));
  if (!allFinite(weights) || !allFinite(means) || !allFinite(variances))
    throw std::invalid_argument("Gmm: values are not all finite");
  if ((weights.array() < 0).any()) throw std::invalid_argument("Gmm: negative weight");
  if (std::abs(weights.cast<double>().sum() - 1.0) > 1e-3)
    throw std::invalid_argument("Gmm: weights sum to " + std::to_string(weights.sum()) + ", not 1");
  if ((variances.array() <= 0).any()) throw std::invalid_argument("Gmm: variances must be positive");
}

double Gmm::posteriors(const Eigen::Ref<const RowMatrixF>& x, RowMatrixF& p) const {
  const int k_count = components(), d = dims();
  if (x.cols() != d)
    throw std::invalid_argument("Gmm::posteriors: rows of " + std::to_string(x.cols()) +
                                " values, the GMM has " + std::to_string(d) + " dims");
  const Eigen::Index n = x.rows();
  p.resize(n, k_count);
  if (n == 0) return 0;
  // log w_k - D/2 log 2 pi - 1/2 sum_d log var_kd, then -1/2 the Mahalanobis distance.
  const RowMatrixF inv_var = variances.cwiseInverse();
  Eigen::VectorXd log_const(k_count);
  const double half_d_log_2pi = 0.5 * d * std::log(2.0 * std::numbers::pi);
  for (int k = 0; k < k_count; ++k)
    log_const[k] = weights[k] < kMinWeight ? -std::numeric_limits<double>::infinity()
                                           : std::log(double(weights[k])) - half_d_log_2pi -
                                                 0.5 * variances.row(k).cast<double>().array().log().sum();
  // Row by row, each distance a vectorised reduction over contiguous floats (the data are
  // row-major): no n x D temporaries.
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto xi = x.row(i).array();
    for (int k = 0; k < k_count; ++k)
      p(i, k) = std::isfinite(log_const[k])
                    ? float(log_const[k]) -
                          0.5f * ((xi - means.row(k).array()).square() * inv_var.row(k).array()).sum()
                    : -std::numeric_limits<float>::infinity();
  }
  double total = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    auto row = p.row(i);
    const float top = row.maxCoeff();
    if (!std::isfinite(top)) {
      // Every density underflowed beyond float (a row ~1e19 from every mean): no evidence
      // either way, so the priors.
      row = weights.transpose();
      total += double(top);
      continue;
    }
    row = (row.array() - top).exp().matrix();
    const float sum = row.sum();
    row /= sum;
    total += double(top) + std::log(double(sum));
  }
  // Skipped components exactly 0 (a vectorised exp(-inf) may give a denormal).
  for (int k = 0; k < k_count; ++k)
    if (!std::isfinite(log_const[k])) p.col(k).setZero();
  return total;
}

double Gmm::averageLogLikelihood(const Eigen::Ref<const RowMatrixF>& x) const {
  if (x.rows() == 0) return 0;
  RowMatrixF p;
  return posteriors(x, p) / double(x.rows());
}

// ---------------------------------------------------------------------------------------
// Settings and compatibility

std::string FeatureSettings::describe() const {
  std::ostringstream s;
  s << (extractor.empty() ? "(unknown extractor)" : extractor) << " (max_features=" << sift.max_features
    << " upsample=" << sift.upsample << " octave_layers=" << sift.octave_layers << " sigma=" << sift.sigma
    << " input_blur=" << sift.input_blur << " contrast_threshold=" << sift.contrast_threshold
    << " edge_threshold=" << sift.edge_threshold << ")";
  return s.str();
}

void requireCompatible(const FeatureSettings& trained, const FeatureSettings& used, ExtractorPolicy policy) {
  if (!(trained.sift == used.sift))
    throw std::invalid_argument(
        "the encoding model was trained on " + trained.describe() + " but the descriptors come from " +
        used.describe() + "; SIFT options must be the same (retrain the model, or extract with its options)");
  if (trained.extractor != used.extractor && policy != ExtractorPolicy::AllowOther)
    throw std::invalid_argument(
        "the encoding model was trained on descriptors of " + trained.extractor + " but these come from " +
        used.extractor + "; pass --allow-other-extractor (the two SIFTs' descriptors are interchangeable) or " +
        (trained.extractor == "vulkan-sift"   ? std::string("--backend vulkan")
         : trained.extractor == "opencv-sift" ? std::string("--backend cpu")
                                              : "the extractor " + trained.extractor));
}

// ---------------------------------------------------------------------------------------
// EncodingModel: check and (de)serialisation

void EncodingModel::check() const {
  pca.check();
  gmm.check();
  if (gmm.dims() != pca.outputDims())
    throw std::invalid_argument("EncodingModel: the GMM has " + std::to_string(gmm.dims()) +
                                " dims but the PCA gives " + std::to_string(pca.outputDims()));
  features.sift.check();
}

namespace {

constexpr char kModelMagic[8] = {'J', 'G', 'E', 'N', 'C', 'O', 'D', 'E'};
constexpr uint32_t kModelVersion = 1;

// A float array: uint64 count, then the values.
void putFloats(ByteWriter& w, const float* data, size_t count) {
  w.put(uint64_t(count));
  w.putArray(data, count);
}

class Reader {
 public:
  explicit Reader(std::span<const uint8_t> b) : bytes(b) {}
  template <class T>
  T get(const char* what) {
    T v;
    need(sizeof(T), what);
    std::memcpy(&v, bytes.data() + at, sizeof(T));
    at += sizeof(T);
    return v;
  }
  std::string getString(const char* what) {
    const uint32_t n = get<uint32_t>(what);
    need(n, what);
    std::string s(reinterpret_cast<const char*>(bytes.data() + at), n);
    at += n;
    return s;
  }
  void getFloats(float* data, size_t count, const char* what) {
    const uint64_t n = get<uint64_t>(what);
    if (n != count)
      throw std::runtime_error("encoding model: " + std::string(what) + " holds " + std::to_string(n) +
                               " values where its shape needs " + std::to_string(count));
    need(n * sizeof(float), what);
    std::memcpy(data, bytes.data() + at, n * sizeof(float));
    at += n * sizeof(float);
  }
  void need(uint64_t n, const char* what) const {
    if (bytes.size() - at < n)
      throw std::runtime_error("encoding model: truncated in " + std::string(what) + " (" +
                               std::to_string(bytes.size()) + " bytes)");
  }
  std::span<const uint8_t> bytes;
  size_t at = 0;
};

int32_t getDim(Reader& r, const char* what) {
  const auto v = r.get<int32_t>(what);
  if (v < 1 || v > (1 << 16))
    throw std::runtime_error("encoding model: " + std::string(what) + " = " + std::to_string(v) +
                             " is not a plausible size");
  return v;
}

}  // namespace

std::vector<uint8_t> EncodingModel::serialize() const {
  check();
  ByteWriter w;
  for (char c : kModelMagic) w.put(c);
  w.put(kModelVersion);
  w.putString(features.extractor);
  const SiftOptions& s = features.sift;
  w.put(int32_t(s.max_features));
  w.put(uint8_t(s.upsample));
  w.put(int32_t(s.octave_layers));
  w.put(s.sigma);
  w.put(s.input_blur);
  w.put(s.contrast_threshold);
  w.put(s.edge_threshold);
  w.put(int32_t(pca.inputDims()));
  w.put(int32_t(pca.outputDims()));
  w.put(int32_t(gmm.components()));
  putFloats(w, pca.mean.data(), pca.mean.size());
  putFloats(w, pca.components.data(), pca.components.size());
  putFloats(w, pca.eigenvalues.data(), pca.eigenvalues.size());
  putFloats(w, gmm.weights.data(), gmm.weights.size());
  putFloats(w, gmm.means.data(), gmm.means.size());
  putFloats(w, gmm.variances.data(), gmm.variances.size());
  return std::move(w.out);
}

EncodingModel EncodingModel::deserialize(std::span<const uint8_t> bytes) {
  Reader r(bytes);
  for (char c : kModelMagic)
    if (r.get<char>("magic") != c)
      throw std::runtime_error("encoding model: bad magic (not an encoding model)");
  const auto version = r.get<uint32_t>("version");
  if (version != kModelVersion)
    throw std::runtime_error("encoding model: format version " + std::to_string(version) +
                             ", this build reads " + std::to_string(kModelVersion));
  EncodingModel m;
  m.features.extractor = r.getString("extractor name");
  SiftOptions& s = m.features.sift;
  s.max_features = r.get<int32_t>("SIFT options");
  s.upsample = r.get<uint8_t>("SIFT options") != 0;
  s.octave_layers = r.get<int32_t>("SIFT options");
  s.sigma = r.get<double>("SIFT options");
  s.input_blur = r.get<double>("SIFT options");
  s.contrast_threshold = r.get<double>("SIFT options");
  s.edge_threshold = r.get<double>("SIFT options");
  const int in = getDim(r, "PCA input dims"), out = getDim(r, "PCA output dims"),
            k = getDim(r, "GMM components");
  m.pca.mean.resize(in);
  m.pca.components.resize(out, in);
  m.pca.eigenvalues.resize(out);
  m.gmm.weights.resize(k);
  m.gmm.means.resize(k, out);
  m.gmm.variances.resize(k, out);
  r.getFloats(m.pca.mean.data(), m.pca.mean.size(), "PCA mean");
  r.getFloats(m.pca.components.data(), m.pca.components.size(), "PCA components");
  r.getFloats(m.pca.eigenvalues.data(), m.pca.eigenvalues.size(), "PCA eigenvalues");
  r.getFloats(m.gmm.weights.data(), m.gmm.weights.size(), "GMM weights");
  r.getFloats(m.gmm.means.data(), m.gmm.means.size(), "GMM means");
  r.getFloats(m.gmm.variances.data(), m.gmm.variances.size(), "GMM variances");
  if (r.at != bytes.size())
    throw std::runtime_error("encoding model: " + std::to_string(bytes.size() - r.at) +
                             " unexpected trailing bytes");
  try {
    m.check();
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(std::string("encoding model: ") + e.what());
  }
  return m;
}

// ---------------------------------------------------------------------------------------
// FisherEncoder

FisherEncoder::FisherEncoder(EncodingModel model) : model_(std::move(model)) {
  model_.check();
  if (model_.pca.inputDims() != kDescriptorLength)
    throw std::invalid_argument("FisherEncoder: the PCA takes " + std::to_string(model_.pca.inputDims()) +
                                " values per descriptor; SIFT descriptors have " +
                                std::to_string(kDescriptorLength));
}

std::vector<float> FisherEncoder::encode(const cv::Mat& descriptors) {
  const RowMatrixF fv = encodeBatch({descriptors});
  return std::vector<float>(fv.data(), fv.data() + fv.size());
}

CpuFisherEncoder::CpuFisherEncoder(EncodingModel model) : FisherEncoder(std::move(model)) {}

namespace {

Eigen::Map<const RowMatrixF> asMatrix(const cv::Mat& f) {
  return Eigen::Map<const RowMatrixF>(f.ptr<float>(), f.rows, f.cols);
}

}  // namespace

RowMatrixF CpuFisherEncoder::project(const cv::Mat& descriptors) {
  const cv::Mat f = descriptorsAsFloat(descriptors, "encoder input");
  const auto t0 = std::chrono::steady_clock::now();
  RowMatrixF y = model_.pca.project(asMatrix(f));
  times_ = {{"pca", msSince(t0)}};
  return y;
}

Eigen::VectorXf CpuFisherEncoder::encodeProjected(const Eigen::Ref<const RowMatrixF>& y) const {
  const Gmm& gmm = model_.gmm;
  const int k_count = gmm.components(), d = gmm.dims();
  const Eigen::Index n = y.rows();
  Eigen::VectorXf fv = Eigen::VectorXf::Zero(2 * k_count * d);
  if (n == 0) return fv;
  RowMatrixF q;
  gmm.posteriors(y, q);
  const RowMatrixF inv_sigma = gmm.variances.cwiseInverse().cwiseSqrt();
  std::vector<Eigen::Index> rows;
  for (int k = 0; k < k_count; ++k) {
    if (gmm.weights[k] < kPosteriorFloor) continue;
    Eigen::Map<Eigen::VectorXf> u(fv.data() + k * d, d), v(fv.data() + (k_count + k) * d, d);
    rows.clear();
    for (Eigen::Index i = 0; i < n; ++i)
      if (q(i, k) >= kPosteriorFloor) rows.push_back(i);
    for (Eigen::Index i : rows) {
      const auto diff = (y.row(i) - gmm.means.row(k)).array() * inv_sigma.row(k).array();
      u.array() += q(i, k) * diff.transpose();
      v.array() += q(i, k) * (diff.square() - 1.0f).transpose();
    }
    u *= 1.0f / (float(n) * std::sqrt(gmm.weights[k]));
    v *= 1.0f / (float(n) * std::sqrt(2.0f * gmm.weights[k]));
  }
  fv = fv.array().sign() * fv.array().abs().sqrt();
  fv /= std::max(fv.norm(), 1e-12f);
  return fv;
}

RowMatrixF CpuFisherEncoder::encodeBatch(const std::vector<cv::Mat>& sets) {
  RowMatrixF out(static_cast<Eigen::Index>(sets.size()), model_.fisherDims());
  double pca_ms = 0, fisher_ms = 0;
  for (size_t b = 0; b < sets.size(); ++b) {
    const cv::Mat f = descriptorsAsFloat(sets[b], "encoder input");
    const auto t0 = std::chrono::steady_clock::now();
    const RowMatrixF y = model_.pca.project(asMatrix(f));
    const auto t1 = std::chrono::steady_clock::now();
    out.row(static_cast<Eigen::Index>(b)) = encodeProjected(y).transpose();
    pca_ms += std::chrono::duration<double, std::milli>(t1 - t0).count();
    fisher_ms += msSince(t1);
  }
  times_ = {{"pca", pca_ms}, {"fisher", fisher_ms}};
  return out;
}

}  // namespace jaguar
