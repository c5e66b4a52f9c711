#include "index_builder/training.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <limits>
#include <mutex>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>

#include "pipeline/matcher.hpp"

namespace jaguar {
namespace {

using Index = Eigen::Index;

// Rows are cut into parts that depend on the row count only, each with its own accumulators,
// which are added up in part order: results are bit-identical for any number of threads.
constexpr Index kMinPartRows = 1024;
constexpr Index kMaxParts = 64;

// The E-step works on blocks of rows held transposed (one column per row), in tiles of
// kTile rows: the tile's distance accumulators stay in registers over all dims.
constexpr int kTile = 16;
constexpr Index kBlockRows = 256;
static_assert(kBlockRows % kTile == 0);
using TileF = Eigen::Array<float, kTile, 1>;

// Largest K an encoding model can hold (EncodingModel::deserialize's plausible sizes).
constexpr int kMaxComponents = 1 << 16;

int resolveThreads(int threads) {
  if (threads > 0) return threads;
  return std::max(1u, std::thread::hardware_concurrency());
}

struct Parts {
  explicit Parts(Index rows) : n(rows), count(std::clamp<Index>(rows / kMinPartRows, 1, kMaxParts)) {}
  Index begin(Index p) const { return n * p / count; }
  Index end(Index p) const { return n * (p + 1) / count; }
  Index n, count;
};

// Calls fn(p) for every part p on up to `threads` threads, each taking the next free part;
// rethrows the first exception once all have stopped.
template <class Fn>
void forEachPart(const Parts& parts, int threads, const Fn& fn) {
  const int workers = static_cast<int>(std::min<Index>(threads, parts.count));
  if (workers <= 1) {
    for (Index p = 0; p < parts.count; ++p) fn(p);
    return;
  }
  std::atomic<Index> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&] {
    try {
      for (Index p = next++; p < parts.count; p = next++) fn(p);
    } catch (...) {
      const std::lock_guard lock(error_mutex);
      if (!error) error = std::current_exception();
      next = parts.count;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < workers; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

// ---------------------------------------------------------------------------------------
// EM state

// The mixture as EM updates it, in double, with means relative to `shift` (the data mean):
// the second moments summed about it cancel far less than raw ones would.
struct MixtureD {
  Eigen::VectorXd weights;
  Eigen::MatrixXd means, variances;  // K x D
};

// The same in float, as the E-step uses it: 1 / variance and the per-component constant
// log w_k - D/2 log 2 pi - 1/2 sum_d log var_kd (-inf for components Gmm::posteriors skips).
struct MixtureF {
  explicit MixtureF(const MixtureD& m) : means(m.means.cast<float>()) {
    const RowMatrixF variances = m.variances.cast<float>();
    inv_var = variances.cwiseInverse();
    const Index k_count = m.weights.size(), d = m.means.cols();
    log_const.resize(k_count);
    const double half_d_log_2pi = 0.5 * double(d) * std::log(2.0 * std::numbers::pi);
    for (Index k = 0; k < k_count; ++k) {
      const float w = float(m.weights[k]);
      log_const[k] = w < Gmm::kMinWeight ? -std::numeric_limits<float>::infinity()
                                         : float(std::log(double(w)) - half_d_log_2pi -
                                                 0.5 * variances.row(k).cast<double>().array().log().sum());
    }
  }
  bool active(Index k) const { return std::isfinite(log_const[k]); }

  RowMatrixF means, inv_var;  // K x D
  Eigen::VectorXf log_const;
};

// What one E-step pass over a part adds up: the M-step's sufficient statistics, the
// log-likelihood, and the rows worst explained (for re-seeding empty components).
struct PartStats {
  PartStats(Index k_count, Index d)
      : mass(Eigen::VectorXd::Zero(k_count)), moments(Eigen::MatrixXd::Zero(2 * d, k_count)) {}
  Eigen::VectorXd mass;     // K: sum_i q_ik
  Eigen::MatrixXd moments;  // 2D x K: sum_i q_ik x_i (rows 0..D-1) and sum_i q_ik x_i^2 (rows D..2D-1)
  double log_likelihood = 0;
  std::vector<std::pair<double, Index>> worst;  // max-heap of (log p(x_i), i), the lowest few
};

void keepWorst(std::vector<std::pair<double, Index>>& heap, size_t keep, std::pair<double, Index> row) {
  if (heap.size() < keep) {
    heap.push_back(row);
    std::push_heap(heap.begin(), heap.end());
  } else if (row < heap.front()) {
    std::pop_heap(heap.begin(), heap.end());
    heap.back() = row;
    std::push_heap(heap.begin(), heap.end());
  }
}

// One E-step over the rows of a part, accumulating its statistics. Distances are summed as
// (x - mu)^2 / var directly, in float: the expansion x^2/var - 2 x mu/var + mu^2/var would
// be matrix products, but cancels badly for rows near a mean far from the origin.
void expectation(const Eigen::Ref<const RowMatrixF>& data, const Eigen::VectorXf& shift,
                 const MixtureF& model, Index first, Index last, size_t keep_worst, PartStats& stats) {
  const Index k_count = model.means.rows(), d = model.means.cols();
  RowMatrixF xt = RowMatrixF::Zero(2 * d, kBlockRows);   // x - shift, then its square; a column a row
  RowMatrixF q = RowMatrixF::Zero(k_count, kBlockRows);  // log w_k p(x | k), then posteriors
  Eigen::MatrixXf moments(2 * d, k_count);
  Eigen::RowVectorXf top(kBlockRows), sum(kBlockRows);
  for (Index row0 = first; row0 < last; row0 += kBlockRows) {
    const Index rows = std::min(kBlockRows, last - row0);
    // Transposed a tile at a time: the tile's rows stay in L1 and each dim's values are
    // stored together (a row at a time would store 1 KiB apart, into a few cache sets).
    // Columns past `rows` in the last tile keep earlier, finite values: computed, not used.
    for (Index t0 = 0; t0 < rows; t0 += kTile) {
      const Index tile_rows = std::min<Index>(kTile, rows - t0);
      for (Index j = 0; j < d; ++j) {
        for (Index t = 0; t < tile_rows; ++t) {
          const float v = data(row0 + t0 + t, j) - shift[j];
          xt(j, t0 + t) = v;
          xt(d + j, t0 + t) = v * v;
        }
      }
    }

    for (Index t0 = 0; t0 < rows; t0 += kTile) {
      for (Index k = 0; k < k_count; ++k) {
        if (!model.active(k)) continue;
        const float* mu = model.means.row(k).data();
        const float* iv = model.inv_var.row(k).data();
        TileF dist = TileF::Zero();
        for (Index j = 0; j < d; ++j) dist += (TileF::Map(&xt(j, t0)) - mu[j]).square() * iv[j];
        TileF::Map(&q(k, t0)) = model.log_const[k] - 0.5f * dist;
      }
    }

    // Log-sum-exp over the components of each row (column of q), vectorised along the rows.
    top.setConstant(-std::numeric_limits<float>::infinity());
    for (Index k = 0; k < k_count; ++k)
      if (model.active(k)) top = top.cwiseMax(q.row(k));
    sum.setZero();
    for (Index k = 0; k < k_count; ++k) {
      if (model.active(k)) {
        q.row(k) = (q.row(k) - top).array().exp().matrix();
        sum += q.row(k);
      } else {
        q.row(k).setZero();  // Eigen's vectorised exp(-inf) is 3e-39, not 0
      }
    }
    for (Index i = 0; i < rows; ++i) {
      const double ll = double(top[i]) + std::log(double(sum[i]));
      stats.log_likelihood += ll;
      keepWorst(stats.worst, keep_worst, {ll, row0 + i});
    }
    const Eigen::RowVectorXf inv_sum = sum.cwiseInverse();
    for (Index k = 0; k < k_count; ++k) q.row(k).array() *= inv_sum.array();

    // Sums over a block in float (256 terms), over blocks in double.
    stats.mass += q.leftCols(rows).rowwise().sum().cast<double>();
    moments.noalias() = xt.leftCols(rows) * q.leftCols(rows).transpose();
    stats.moments += moments.cast<double>();
  }
}

struct Pass {
  double average_log_likelihood = 0;
  Eigen::VectorXd mass;
  Eigen::MatrixXd moments;
  std::vector<std::pair<double, Index>> worst;  // ascending
};

Pass expectationPass(const Eigen::Ref<const RowMatrixF>& data, const Eigen::VectorXf& shift,
                     const MixtureD& mixture, const Parts& parts, int threads) {
  const MixtureF model(mixture);
  const Index k_count = mixture.weights.size(), d = data.cols();
  const size_t keep = size_t(k_count);
  std::vector<PartStats> stats(size_t(parts.count), PartStats(k_count, d));
  forEachPart(parts, threads, [&](Index p) {
    expectation(data, shift, model, parts.begin(p), parts.end(p), keep, stats[size_t(p)]);
  });
  Pass pass;
  pass.mass = Eigen::VectorXd::Zero(k_count);
  pass.moments = Eigen::MatrixXd::Zero(2 * d, k_count);
  double ll = 0;
  for (PartStats& s : stats) {
    pass.mass += s.mass;
    pass.moments += s.moments;
    ll += s.log_likelihood;
    pass.worst.insert(pass.worst.end(), s.worst.begin(), s.worst.end());
  }
  std::sort(pass.worst.begin(), pass.worst.end());
  pass.worst.resize(std::min(pass.worst.size(), keep));
  pass.average_log_likelihood = ll / double(data.rows());
  return pass;
}

// The M-step from a pass's statistics. Returns whether a component was empty and re-seeded:
// at the rows worst explained, with the data's variance and weight 1/K before renormalising.
bool maximization(const Eigen::Ref<const RowMatrixF>& data, const Eigen::VectorXf& shift, const Pass& pass,
                  const Eigen::VectorXd& data_variance, const Eigen::VectorXd& floor, MixtureD& mixture) {
  const Index k_count = mixture.weights.size(), d = data.cols();
  size_t next_worst = 0;
  for (Index k = 0; k < k_count; ++k) {
    const double mass = pass.mass[k];
    // Empty: with a weight under kMinWeight, Gmm::posteriors (and the E-step) would skip it.
    if (!(mass >= Gmm::kMinWeight * double(data.rows()))) {
      const Index row = pass.worst.at(next_worst++).second;
      mixture.means.row(k) = (data.row(row) - shift.transpose()).cast<double>();
      mixture.variances.row(k) = data_variance.transpose();
      mixture.weights[k] = double(data.rows()) / double(k_count);
      continue;
    }
    const Eigen::VectorXd mean = pass.moments.col(k).head(d) / mass;
    const Eigen::VectorXd var = pass.moments.col(k).tail(d) / mass - mean.cwiseAbs2();
    mixture.means.row(k) = mean.transpose();
    mixture.variances.row(k) = var.cwiseMax(floor).transpose();
    mixture.weights[k] = mass;
  }
  mixture.weights /= mixture.weights.sum();
  return next_worst > 0;
}

// k-means++ seeding: the first mean a uniformly drawn row, each next one a row drawn with
// probability proportional to its squared distance to the nearest mean so far.
Eigen::MatrixXd seedMeans(const Eigen::Ref<const RowMatrixF>& data, int k_count, uint64_t seed,
                          const Parts& parts, int threads) {
  const Index n = data.rows(), d = data.cols();
  std::mt19937_64 rng(seed);
  Eigen::MatrixXd means(k_count, d);
  Eigen::VectorXf nearest = Eigen::VectorXf::Constant(n, std::numeric_limits<float>::infinity());
  std::vector<double> part_sum(size_t(parts.count));
  Index chosen = std::uniform_int_distribution<Index>(0, n - 1)(rng);
  for (int k = 0;; ++k) {
    const Eigen::RowVectorXf center = data.row(chosen);
    means.row(k) = center.cast<double>();
    if (k + 1 == k_count) break;
    forEachPart(parts, threads, [&](Index p) {
      double s = 0;
      for (Index i = parts.begin(p); i < parts.end(p); ++i) {
        nearest[i] = std::min(nearest[i], (data.row(i) - center).squaredNorm());
        s += nearest[i];
      }
      part_sum[size_t(p)] = s;
    });
    double total = 0;
    for (double s : part_sum) total += s;
    if (!(total > 0)) {  // every row is on a mean already: fewer distinct rows than components
      chosen = std::uniform_int_distribution<Index>(0, n - 1)(rng);
      continue;
    }
    // The first row whose running sum passes u, summed in the same order as part_sum; a
    // rounding shortfall falls on the last row with weight.
    double u = std::uniform_real_distribution<double>(0.0, total)(rng);
    Index p = -1;
    for (Index part = 0; part < parts.count; ++part) {
      if (!(part_sum[size_t(part)] > 0)) continue;
      p = part;
      if (u < part_sum[size_t(part)]) break;
      u -= part_sum[size_t(part)];
    }
    double run = 0;
    for (Index i = parts.begin(p); i < parts.end(p); ++i) {
      if (!(nearest[i] > 0)) continue;
      chosen = i;
      run += nearest[i];
      if (run > u) break;
    }
  }
  return means;
}

// Column means and variances (about the mean: not E[x^2] - E[x]^2, which cancels), in double.
Eigen::VectorXd columnMean(const Eigen::Ref<const RowMatrixF>& data, const Parts& parts, int threads) {
  std::vector<Eigen::VectorXd> acc(size_t(parts.count));
  forEachPart(parts, threads, [&](Index p) {
    acc[size_t(p)] = Eigen::VectorXd::Zero(data.cols());
    for (Index b = parts.begin(p); b < parts.end(p); b += kBlockRows) {
      const Index rows = std::min(kBlockRows, parts.end(p) - b);
      acc[size_t(p)] += data.middleRows(b, rows).cast<double>().colwise().sum().transpose();
    }
  });
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(data.cols());
  for (const auto& a : acc) mean += a;
  return mean / double(data.rows());
}

Eigen::VectorXd columnVariance(const Eigen::Ref<const RowMatrixF>& data, const Eigen::VectorXd& mean,
                               const Parts& parts, int threads) {
  std::vector<Eigen::VectorXd> acc(size_t(parts.count));
  forEachPart(parts, threads, [&](Index p) {
    acc[size_t(p)] = Eigen::VectorXd::Zero(data.cols());
    for (Index b = parts.begin(p); b < parts.end(p); b += kBlockRows) {
      const Index rows = std::min(kBlockRows, parts.end(p) - b);
      acc[size_t(p)] += (data.middleRows(b, rows).cast<double>().rowwise() - mean.transpose())
                            .cwiseAbs2()
                            .colwise()
                            .sum()
                            .transpose();
    }
  });
  Eigen::VectorXd variance = Eigen::VectorXd::Zero(data.cols());
  for (const auto& a : acc) variance += a;
  return variance / double(data.rows());
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Sampling and PCA

RowMatrixF sampleDescriptors(const std::vector<cv::Mat>& per_image, uint64_t max_rows, uint64_t seed) {
  uint64_t total = 0;
  for (size_t i = 0; i < per_image.size(); ++i) {
    const cv::Mat& m = per_image[i];
    if (m.empty()) continue;
    if (m.dims != 2 || m.cols != kDescriptorLength || (m.type() != CV_32FC1 && m.type() != CV_8UC1))
      throw std::invalid_argument("sampleDescriptors: descriptors of image " + std::to_string(i) +
                                  " must be CV_32FC1 or CV_8UC1 with " + std::to_string(kDescriptorLength) +
                                  " columns, one row each; got " + std::to_string(m.rows) + "x" +
                                  std::to_string(m.cols) + " " + cv::typeToString(m.type()));
    total += uint64_t(m.rows);
  }
  const uint64_t want = std::min(total, max_rows);
  RowMatrixF out(static_cast<Index>(want), kDescriptorLength);
  // Selection sampling (Knuth's algorithm S): each row in turn is taken with probability
  // (rows still wanted) / (rows not yet seen), which makes every subset of `want` rows
  // equally likely, in one pass with no memory beyond the output, in input order.
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  uint64_t seen = 0, taken = 0;
  for (size_t i = 0; i < per_image.size() && taken < want; ++i) {
    const cv::Mat& m = per_image[i];
    if (m.empty()) continue;  // counted as no rows above, whatever its shape
    for (int r = 0; r < m.rows && taken < want; ++r, ++seen) {
      if (uniform(rng) * double(total - seen) >= double(want - taken)) continue;
      auto row = out.row(static_cast<Index>(taken++));
      if (m.type() == CV_8UC1) {
        row = Eigen::Map<const Eigen::Matrix<uint8_t, 1, kDescriptorLength>>(m.ptr<uint8_t>(r)).cast<float>();
      } else {
        row = Eigen::Map<const Eigen::RowVectorXf>(m.ptr<float>(r), kDescriptorLength);
        if (!row.allFinite())
          throw std::invalid_argument("sampleDescriptors: descriptor " + std::to_string(r) + " of image " +
                                      std::to_string(i) + " has NaN or infinite values");
      }
    }
  }
  return out;
}

Pca trainPca(const Eigen::Ref<const RowMatrixF>& samples, int output_dims) {
  const Index n = samples.rows(), d = samples.cols();
  if (d < 1) throw std::invalid_argument("trainPca: samples have no columns");
  if (n < 2)
    throw std::invalid_argument("trainPca: " + std::to_string(n) + " samples; a covariance needs at least 2");
  if (output_dims < 1 || output_dims > d)
    throw std::invalid_argument("trainPca: output_dims = " + std::to_string(output_dims) + " must be 1.." +
                                std::to_string(d) + " (the samples' dims)");
  if (!samples.allFinite()) throw std::invalid_argument("trainPca: samples contain NaN or infinite values");

  // Mean, then the covariance about it (not E[xx'] - mm', which cancels), both in double.
  const Parts parts(n);
  const int threads = resolveThreads(0);
  const Eigen::VectorXd mean = columnMean(samples, parts, threads);
  std::vector<Eigen::MatrixXd> acc(size_t(parts.count));
  forEachPart(parts, threads, [&](Index p) {
    Eigen::MatrixXd& c = acc[size_t(p)];
    c = Eigen::MatrixXd::Zero(d, d);
    for (Index b = parts.begin(p); b < parts.end(p); b += kBlockRows) {
      const Index rows = std::min(kBlockRows, parts.end(p) - b);
      const Eigen::MatrixXd centered =
          samples.middleRows(b, rows).cast<double>().rowwise() - mean.transpose();
      c.selfadjointView<Eigen::Lower>().rankUpdate(centered.transpose());
    }
  });
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(d, d);
  for (const auto& c : acc) cov += c;
  cov /= double(n - 1);

  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(cov);  // reads the lower triangle
  if (solver.info() != Eigen::Success) throw std::runtime_error("trainPca: the eigensolver did not converge");
  Pca pca;
  pca.mean = mean.cast<float>();
  pca.components.resize(output_dims, d);
  pca.eigenvalues.resize(output_dims);
  for (int r = 0; r < output_dims; ++r) {
    const Index c = d - 1 - r;  // eigenvalues come in increasing order
    pca.eigenvalues[r] = float(std::max(0.0, solver.eigenvalues()[c]));
    auto row = pca.components.row(r);
    row = solver.eigenvectors().col(c).cast<float>().transpose();
    // The sign is fixed on the float values, so that the convention holds for what is stored.
    Index largest = 0;
    row.cwiseAbs().maxCoeff(&largest);
    if (row[largest] < 0) row = -row;
  }
  return pca;
}

// ---------------------------------------------------------------------------------------
// GMM

void GmmTrainingOptions::check() const {
  if (components < 1 || components > kMaxComponents)
    throw std::invalid_argument("GmmTrainingOptions::components = " + std::to_string(components) +
                                " must be 1.." + std::to_string(kMaxComponents));
  if (max_iterations < 1)
    throw std::invalid_argument("GmmTrainingOptions::max_iterations = " + std::to_string(max_iterations) +
                                " must be at least 1");
  if (!(tolerance >= 0) || !std::isfinite(tolerance))
    throw std::invalid_argument("GmmTrainingOptions::tolerance = " + std::to_string(tolerance) +
                                " must be finite and >= 0 (e.g. 1e-6)");
  if (!(variance_floor > 0 && variance_floor <= 1))
    throw std::invalid_argument("GmmTrainingOptions::variance_floor = " + std::to_string(variance_floor) +
                                " must be in (0, 1]: a fraction of the data's variance (e.g. 1e-4)");
  if (threads < 0)
    throw std::invalid_argument("GmmTrainingOptions::threads = " + std::to_string(threads) +
                                " must be >= 0 (0 = one per hardware thread)");
}

GmmTrainingResult trainGmm(const Eigen::Ref<const RowMatrixF>& data, const GmmTrainingOptions& options) {
  options.check();
  const Index n = data.rows(), d = data.cols();
  const int k_count = options.components;
  if (d < 1) throw std::invalid_argument("trainGmm: data have no columns");
  if (n < k_count)
    throw std::invalid_argument("trainGmm: " + std::to_string(n) + " rows for " + std::to_string(k_count) +
                                " components; EM needs at least one row per component (sample more "
                                "descriptors or lower GmmTrainingOptions::components)");
  if (!data.allFinite()) throw std::invalid_argument("trainGmm: data contain NaN or infinite values");

  const Parts parts(n);
  const int threads = resolveThreads(options.threads);
  const Eigen::VectorXd mean = columnMean(data, parts, threads);
  const Eigen::VectorXd variance = columnVariance(data, mean, parts, threads);
  const double largest = variance.maxCoeff();
  if (!(largest > 0)) throw std::invalid_argument("trainGmm: all " + std::to_string(n) + " rows are equal");
  // A dimension without variance still needs a positive floor (and a float one).
  const Eigen::VectorXd floor = (options.variance_floor * variance.cwiseMax(1e-12 * largest))
                                    .cwiseMax(double(std::numeric_limits<float>::min()));
  const Eigen::VectorXd data_variance = variance.cwiseMax(floor);
  const Eigen::VectorXf shift = mean.cast<float>();

  MixtureD mixture;
  mixture.weights = Eigen::VectorXd::Constant(k_count, 1.0 / k_count);
  mixture.means =
      seedMeans(data, k_count, options.seed, parts, threads).rowwise() - shift.cast<double>().transpose();
  mixture.variances = data_variance.transpose().replicate(k_count, 1);

  // Each pass is the E-step of the current mixture (its log-likelihood) and the statistics of
  // the M-step that follows: the mixture returned is the one whose log-likelihood is reported.
  GmmTrainingResult result;
  Pass pass = expectationPass(data, shift, mixture, parts, threads);
  int small_steps = 0;  // consecutive iterations below the tolerance
  for (int it = 1; it <= options.max_iterations; ++it) {
    const bool reseeded = maximization(data, shift, pass, data_variance, floor, mixture);
    const double previous = pass.average_log_likelihood;
    pass = expectationPass(data, shift, mixture, parts, threads);
    result.iterations = it;
    if (options.progress) options.progress(it, pass.average_log_likelihood);
    // Re-seeding may lower the likelihood for an iteration: no verdict on that one. EM
    // crawls across plateaus before climbing again (on 1M rows it stalled for an iteration at
    // -236.8 and reached -229.4 ten later), so only a run of small steps ends it.
    const bool small = !reseeded && std::abs(pass.average_log_likelihood - previous) <
                                        options.tolerance * std::abs(pass.average_log_likelihood);
    small_steps = small ? small_steps + 1 : 0;
    if (small_steps >= GmmTrainingOptions::kSmallStepsToStop) {
      result.converged = true;
      break;
    }
  }
  result.average_log_likelihood = pass.average_log_likelihood;
  result.gmm.weights = mixture.weights.cast<float>();
  result.gmm.means = (mixture.means.rowwise() + shift.cast<double>().transpose()).cast<float>();
  result.gmm.variances = mixture.variances.cast<float>();
  result.gmm.check();
  return result;
}

// ---------------------------------------------------------------------------------------
// The whole model

EncodingModel trainEncodingModel(const std::vector<cv::Mat>& per_image, const FeatureSettings& features,
                                 const EncodingTrainingOptions& options) {
  if (options.pca_dims < 1 || options.pca_dims > kDescriptorLength)
    throw std::invalid_argument("EncodingTrainingOptions::pca_dims = " + std::to_string(options.pca_dims) +
                                " must be 1.." + std::to_string(kDescriptorLength));
  options.gmm.check();
  features.sift.check();
  const uint64_t needed = uint64_t(std::max(2, options.gmm.components));
  if (options.max_samples < needed)
    throw std::invalid_argument(
        "EncodingTrainingOptions::max_samples = " + std::to_string(options.max_samples) + " is below the " +
        std::to_string(needed) + " descriptors training needs");

  RowMatrixF samples = sampleDescriptors(per_image, options.max_samples, options.seed);
  if (uint64_t(samples.rows()) < needed)
    throw std::invalid_argument(
        "trainEncodingModel: " + std::to_string(samples.rows()) + " descriptors in " +
        std::to_string(per_image.size()) + " images, too few: the PCA needs 2 and a GMM of " +
        std::to_string(options.gmm.components) +
        " components one per component; add reference images or lower gmm.components");
  EncodingModel model;
  model.features = features;
  model.pca = trainPca(samples, options.pca_dims);
  const RowMatrixF projected = model.pca.project(samples);
  samples = RowMatrixF();  // give its memory back before EM
  model.gmm = trainGmm(projected, options.gmm).gmm;
  model.check();
  return model;
}

}  // namespace jaguar
