#include "retrieval/vocabulary.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <mutex>
#include <opencv2/calib3d.hpp>
#include <random>
#include <stdexcept>
#include <string>

#include "pipeline/byte_writer.hpp"
#include "pipeline/parallel.hpp"
#include "retrieval/random_rotation.hpp"

namespace jaguar {
namespace {

static_assert(std::endian::native == std::endian::little);

constexpr int kDims = 128;
constexpr int32_t kNoChild = Vocabulary::kNoChild;
constexpr char kVocabularyMagic[8] = {'J', 'A', 'G', 'U', 'A', 'R', 'V', 'B'};
// 2: centres in bytes of a step (1: floats).
constexpr uint32_t kFormatVersion = 2;

using Matrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

void requireDescriptors(const cv::Mat& d, const char* what) {
  if (!d.empty() && (d.cols != kDims || (d.type() != CV_8U && d.type() != CV_32F)))
    throw std::invalid_argument(std::string(what) + ": descriptors must be N x 128, CV_8U or CV_32F");
}

// RootSIFT of descriptor row `r` into out[128]: sqrt(d / sum(d)); a zero descriptor stays zero.
void rootSift(const cv::Mat& d, int r, float* out) {
  float sum = 0;
  if (d.type() == CV_8U) {
    const uint8_t* p = d.ptr<uint8_t>(r);
    for (int i = 0; i < kDims; ++i) sum += float(p[i]);
    const float s = sum > 0 ? 1.0f / sum : 0.0f;
    for (int i = 0; i < kDims; ++i) out[i] = std::sqrt(float(p[i]) * s);
  } else {
    const float* p = d.ptr<float>(r);
    for (int i = 0; i < kDims; ++i) sum += std::max(p[i], 0.0f);
    const float s = sum > 0 ? 1.0f / sum : 0.0f;
    for (int i = 0; i < kDims; ++i) out[i] = std::sqrt(std::max(p[i], 0.0f) * s);
  }
}

Matrix rootSiftRows(const cv::Mat& d) {
  Matrix m(d.rows, kDims);
  parallelFor(
      d.rows,
      [&](int64_t r0, int64_t r1) {
        for (int64_t r = r0; r < r1; ++r) rootSift(d, int(r), m.row(r).data());
      },
      4096);
  return m;
}

// One node's k-means: `k` centres of the rows `samples` of `x`, and each sample's centre.
struct Split {
  Matrix centres;
  std::vector<int> assignment;
};

Split kmeans(const Matrix& x, const std::vector<int32_t>& samples, int k, int iterations, uint64_t seed) {
  const Eigen::Index n = Eigen::Index(samples.size());
  Matrix data(n, kDims);
  for (Eigen::Index i = 0; i < n; ++i) data.row(i) = x.row(samples[size_t(i)]);
  std::mt19937_64 rng(seed);
  // k-means++ seeding.
  Split s;
  s.centres.resize(k, kDims);
  s.centres.row(0) = data.row(Eigen::Index(rng() % uint64_t(n)));
  Eigen::VectorXf nearest = (data.rowwise() - s.centres.row(0)).rowwise().squaredNorm();
  for (int c = 1; c < k; ++c) {
    const double total = nearest.cast<double>().sum();
    Eigen::Index pick = Eigen::Index(rng() % uint64_t(n));
    if (total > 0) {
      double u = std::uniform_real_distribution<double>(0, total)(rng);
      for (Eigen::Index i = 0; i < n; ++i) {
        u -= nearest[i];
        if (u <= 0) {
          pick = i;
          break;
        }
      }
    }
    s.centres.row(c) = data.row(pick);
    nearest = nearest.cwiseMin((data.rowwise() - s.centres.row(c)).rowwise().squaredNorm());
  }
  s.assignment.assign(size_t(n), 0);
  for (int it = 0; it <= iterations; ++it) {
    const Eigen::VectorXf norms = s.centres.rowwise().squaredNorm();
    const Matrix dots = data * s.centres.transpose();  // n x k
    for (Eigen::Index i = 0; i < n; ++i) {
      int best = 0;
      float best_d = std::numeric_limits<float>::infinity();
      for (int c = 0; c < k; ++c) {
        const float d = norms[c] - 2 * dots(i, c);
        if (d < best_d) best_d = d, best = c;
      }
      s.assignment[size_t(i)] = best;
    }
    if (it == iterations) break;  // the last pass only assigns
    Matrix sums = Matrix::Zero(k, kDims);
    std::vector<int64_t> counts(size_t(k), 0);
    for (Eigen::Index i = 0; i < n; ++i) {
      sums.row(s.assignment[size_t(i)]) += data.row(i);
      ++counts[size_t(s.assignment[size_t(i)])];
    }
    for (int c = 0; c < k; ++c)  // an empty cluster keeps its centre
      if (counts[size_t(c)] > 0) s.centres.row(c) = sums.row(c) / float(counts[size_t(c)]);
  }
  return s;
}

[[noreturn]] void malformed(const char* what, const std::string& why) {
  throw std::runtime_error(std::string(what) + ": " + why);
}

// q . centre for a centre in bytes (the caller scales by the step): the bytes widened to
// floats, summed in eight lanes as the compiler vectorises it.
float dotBytes(const float* q, const uint8_t* c) {
  float acc[8] = {};
  for (int i = 0; i < kDims; i += 8)
    for (int l = 0; l < 8; ++l) acc[l] += q[i + l] * float(c[i + l]);
  return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
}

// The squared norm of each centre of `centres` (bytes of `step`).
std::vector<float> centreNorms(std::span<const uint8_t> centres, float step) {
  std::vector<float> norms(centres.size() / kDims);
  for (size_t s = 0; s < norms.size(); ++s) {
    uint32_t sum = 0;
    for (int i = 0; i < kDims; ++i)
      sum += uint32_t(centres[s * kDims + size_t(i)]) * centres[s * kDims + size_t(i)];
    norms[s] = float(sum) * step * step;
  }
  return norms;
}

}  // namespace

void VocabularyOptions::check() const {
  if (branching < 2 || branching > 256)
    throw std::invalid_argument("VocabularyOptions::branching must lie in [2, 256]");
  if (depth < 1 || depth > 8) throw std::invalid_argument("VocabularyOptions::depth must lie in [1, 8]");
  if (std::pow(double(branching), double(depth)) > double(1u << 30))
    throw std::invalid_argument("VocabularyOptions: branching^depth must stay below 2^30 words");
  if (iterations < 1 || iterations > 100)
    throw std::invalid_argument("VocabularyOptions::iterations must lie in [1, 100]");
  if (max_samples < branching)
    throw std::invalid_argument("VocabularyOptions::max_samples must be >= branching");
}

// ---------------------------------------------------------------------------------------
// Vocabulary

Vocabulary Vocabulary::train(const cv::Mat& descriptors, const VocabularyOptions& options,
                             const VocabularyProgress& progress) {
  options.check();
  requireDescriptors(descriptors, "Vocabulary::train");
  if (descriptors.rows < options.branching)
    throw std::invalid_argument("Vocabulary::train: " + std::to_string(descriptors.rows) +
                                " descriptors, fewer than the branching " +
                                std::to_string(options.branching));
  const Matrix x = rootSiftRows(descriptors);
  const int b = options.branching;
  Vocabulary v;
  v.branching_ = b;
  v.depth_ = options.depth;
  struct Task {
    int32_t node;
    std::vector<int32_t> samples;
  };
  std::vector<Task> level(1);
  level[0].node = 0;
  level[0].samples.resize(size_t(descriptors.rows));
  for (int32_t i = 0; i < descriptors.rows; ++i) level[0].samples[size_t(i)] = i;
  int32_t nodes = 1;
  std::vector<float> floats;  // the centres as k-means found them
  size_t done = 0;
  const size_t total = size_t(descriptors.rows) * size_t(options.depth);
  for (int depth = 0; depth < options.depth && !level.empty(); ++depth) {
    std::vector<Split> splits(level.size());
    parallelFor(
        int64_t(level.size()),
        [&](int64_t t0, int64_t t1) {
          for (int64_t t = t0; t < t1; ++t)
            splits[size_t(t)] =
                kmeans(x, level[size_t(t)].samples, b, options.iterations,
                       options.seed * 0x9E3779B97F4A7C15ull + uint64_t(level[size_t(t)].node));
        },
        1);
    floats.resize(size_t(nodes) * size_t(b) * kDims, 0.0f);
    v.child_.resize(size_t(nodes) * size_t(b), kNoChild);
    // Numbering in task order keeps the tree the same whatever the thread count.
    std::vector<Task> next;
    for (size_t t = 0; t < level.size(); ++t) {
      const Task& task = level[t];
      std::vector<std::vector<int32_t>> members(static_cast<size_t>(b));
      for (size_t i = 0; i < task.samples.size(); ++i)
        members[size_t(splits[t].assignment[i])].push_back(task.samples[i]);
      for (int c = 0; c < b; ++c) {
        const size_t slot = size_t(task.node) * size_t(b) + size_t(c);
        if (members[size_t(c)].empty()) continue;  // kNoChild
        std::memcpy(&floats[slot * kDims], splits[t].centres.row(c).data(), kDims * sizeof(float));
        if (depth + 1 < options.depth && members[size_t(c)].size() >= size_t(2 * b)) {
          v.child_[slot] = nodes++;
          next.push_back({v.child_[slot], std::move(members[size_t(c)])});
        } else {
          done += members[size_t(c)].size() * size_t(options.depth - depth - 1);
          v.child_[slot] = -int32_t(v.words_++) - 1;
        }
      }
      done += task.samples.size();
    }
    if (progress) progress(done, total);
    level = std::move(next);
  }
  floats.resize(size_t(nodes) * size_t(b) * kDims, 0.0f);
  v.child_.resize(size_t(nodes) * size_t(b), kNoChild);
  // In bytes of one step for the whole tree: the largest component is 255 (RootSIFT
  // components are non-negative, so their means are too).
  const float largest = floats.empty() ? 0.0f : *std::max_element(floats.begin(), floats.end());
  v.step_ = largest > 0 ? largest / 255.0f : 1.0f;
  v.owned_.resize(floats.size());
  for (size_t i = 0; i < floats.size(); ++i)
    v.owned_[i] = uint8_t(std::clamp(std::lround(floats[i] / v.step_), 0L, 255L));
  v.centres_ = v.owned_;
  v.norms_ = centreNorms(v.centres_, v.step_);
  v.indexWords();
  return v;
}

void Vocabulary::quantize(const cv::Mat& descriptors, uint32_t* words, int alternatives,
                          uint64_t* signatures) const {
  requireDescriptors(descriptors, "Vocabulary::quantize");
  if (words_ == 0) throw std::logic_error("Vocabulary::quantize: an empty vocabulary");
  if (alternatives < 1 || alternatives > branching_)
    throw std::invalid_argument("Vocabulary::quantize: alternatives must lie in [1, branching]");
  const size_t m = size_t(alternatives);
  parallelFor(
      descriptors.rows,
      [&](int64_t r0, int64_t r1) {
        alignas(16) float v[kDims];
        std::vector<std::pair<float, uint32_t>> leaves;
        for (int64_t r = r0; r < r1; ++r) {
          rootSift(descriptors, int(r), v);
          int32_t node = 0;
          for (;;) {
            const size_t first = size_t(node) * size_t(branching_);
            size_t best = first;
            float best_d = std::numeric_limits<float>::infinity();
            leaves.clear();
            for (size_t s = first; s < first + size_t(branching_); ++s) {
              if (child_[s] == kNoChild) continue;
              const float d = norms_[s] - 2 * step_ * dotBytes(v, &centres_[s * kDims]);
              if (d < best_d) best_d = d, best = s;
              if (child_[s] < 0) leaves.push_back({d, uint32_t(-(child_[s] + 1))});
            }
            if (child_[best] >= 0) {
              node = child_[best];
              continue;
            }
            // The nearest leaf first, then its nearest sibling leaves (repeating the nearest
            // where there are fewer).
            std::partial_sort(leaves.begin(), leaves.begin() + std::min(m, leaves.size()), leaves.end());
            for (size_t a = 0; a < m; ++a)
              words[size_t(r) * m + a] = leaves[std::min(a, leaves.size() - 1)].second;
            if (signatures) {  // the residual to the centre of the word written first
              const uint8_t* centre = &centres_[size_t(word_slot_[words[size_t(r) * m]]) * kDims];
              for (int i = 0; i < kDims; ++i) v[i] -= step_ * float(centre[i]);
              signatures[r] = signatureOf(v);
            }
            break;
          }
        }
      },
      2048);
}

void Vocabulary::indexWords() {
  word_slot_.assign(words_, 0);
  for (size_t s = 0; s < child_.size(); ++s)
    if (child_[s] < 0 && child_[s] != kNoChild) word_slot_[size_t(-(int64_t(child_[s]) + 1))] = uint32_t(s);
}

std::span<const float> Vocabulary::signatureSigns() {
  // Random signs from splitmix64 (integer arithmetic: every machine makes the same).
  static const std::vector<float> signs = [] {
    SplitMix64 rng(0x4A41475541524845ull);  // "JAGUARHE"
    std::vector<float> out(kDims);
    for (float& s : out) s = (rng.next() >> 63) ? -1.0f : 1.0f;
    return out;
  }();
  return signs;
}

uint64_t Vocabulary::signatureOf(const float* residual) {
  // The signs' halves folded (64 sums), then the Walsh-Hadamard transform in place: 64 + 6 x 64
  // additions instead of 64 x 128 products. The kernel does the same additions in the same order.
  const std::span<const float> s = signatureSigns();
  float u[kSignatureBits];
  for (int k = 0; k < kSignatureBits; ++k)
    u[k] = s[size_t(k)] * residual[k] + s[size_t(k + kSignatureBits)] * residual[k + kSignatureBits];
  walshHadamard(u, kSignatureBits);
  uint64_t bits = 0;
  for (int b = 0; b < kSignatureBits; ++b)
    if (u[b] > 0) bits |= uint64_t(1) << b;
  return bits;
}

std::vector<uint64_t> Vocabulary::signatures(const cv::Mat& descriptors,
                                             std::span<const uint32_t> words) const {
  requireDescriptors(descriptors, "Vocabulary::signatures");
  if (words.size() != size_t(std::max(descriptors.rows, 0)))
    throw std::invalid_argument("Vocabulary::signatures: one word per descriptor row needed");
  for (uint32_t w : words)
    if (w >= words_)
      throw std::invalid_argument("Vocabulary::signatures: word " + std::to_string(w) + " out of range");
  std::vector<uint64_t> out(words.size(), 0);
  parallelFor(
      descriptors.rows,
      [&](int64_t r0, int64_t r1) {
        alignas(16) float v[kDims];
        for (int64_t r = r0; r < r1; ++r) {
          rootSift(descriptors, int(r), v);
          const uint8_t* centre = &centres_[size_t(word_slot_[words[size_t(r)]]) * kDims];
          for (int i = 0; i < kDims; ++i) v[i] -= step_ * float(centre[i]);
          out[size_t(r)] = signatureOf(v);
        }
      },
      2048);
  return out;
}

std::vector<uint32_t> Vocabulary::quantize(const cv::Mat& descriptors, int alternatives,
                                           std::vector<uint64_t>* signatures) const {
  std::vector<uint32_t> w(size_t(std::max(descriptors.rows, 0)) * size_t(std::max(alternatives, 1)));
  if (signatures) signatures->assign(size_t(std::max(descriptors.rows, 0)), 0);
  if (!w.empty()) quantize(descriptors, w.data(), alternatives, signatures ? signatures->data() : nullptr);
  return w;
}

std::vector<uint8_t> Vocabulary::serialize() const {
  ByteWriter b;
  b.putArray(kVocabularyMagic, 8);
  b.put(kFormatVersion);
  b.put(uint32_t(branching_));
  b.put(uint32_t(depth_));
  b.put(uint32_t(child_.size() / size_t(std::max(branching_, 1))));
  b.put(words_);
  b.put(step_);
  b.putArray(centres_.data(), centres_.size());
  b.putArray(child_.data(), child_.size());
  return std::move(b.out);
}

Vocabulary Vocabulary::deserialize(std::span<const uint8_t> bytes, bool borrow) {
  const char* what = "vocabulary";
  constexpr size_t kHead = 32;
  if (bytes.size() < kHead) malformed(what, "truncated header (" + std::to_string(bytes.size()) + " bytes)");
  if (std::memcmp(bytes.data(), kVocabularyMagic, 8) != 0) malformed(what, "bad magic (not a vocabulary)");
  uint32_t head[6];
  std::memcpy(head, bytes.data() + 8, sizeof head);
  if (head[0] == 1)
    malformed(what,
              "format version 1 (centres in floats), this build reads 2: retrain it with "
              "`jaguar-index vocab INDEX` (or rebuild the index with this jaguar-index)");
  if (head[0] != kFormatVersion)
    malformed(what, "format version " + std::to_string(head[0]) + ", this build reads " +
                        std::to_string(kFormatVersion));
  Vocabulary v;
  VocabularyOptions o;
  o.branching = int(std::min<uint32_t>(head[1], 1u << 20));
  o.depth = int(std::min<uint32_t>(head[2], 1u << 20));
  try {
    o.check();
  } catch (const std::invalid_argument& e) {
    malformed(what, e.what());
  }
  v.branching_ = o.branching;
  v.depth_ = o.depth;
  const uint64_t nodes = head[3];
  v.words_ = head[4];
  std::memcpy(&v.step_, &head[5], sizeof v.step_);
  if (!(std::isfinite(v.step_) && v.step_ > 0)) malformed(what, "the centres' step is not a positive number");
  const uint64_t slots = nodes * uint64_t(v.branching_);
  if (nodes < 1 || v.words_ < 1 || slots > (uint64_t(1) << 31))
    malformed(what, std::to_string(nodes) + " nodes and " + std::to_string(v.words_) + " words");
  if (bytes.size() != kHead + slots * (kDims + 4))
    malformed(what, std::to_string(bytes.size()) + " bytes for " + std::to_string(nodes) + " nodes");
  const uint8_t* centres = bytes.data() + kHead;
  if (borrow) {
    v.centres_ = {centres, slots * kDims};
  } else {
    v.owned_.assign(centres, centres + slots * kDims);
    v.centres_ = v.owned_;
  }
  v.child_.resize(slots);
  std::memcpy(v.child_.data(), centres + slots * kDims, v.child_.size() * 4);
  // Children come after their parent (breadth-first numbering): the descent always ends.
  for (uint64_t s = 0; s < slots; ++s) {
    const int32_t c = v.child_[s];
    const bool ok = c == kNoChild || (c >= 0 ? uint64_t(c) > s / uint64_t(v.branching_) && uint64_t(c) < nodes
                                             : uint64_t(-(int64_t(c) + 1)) < v.words_);
    if (!ok) malformed(what, "node " + std::to_string(s / uint64_t(v.branching_)) + " has a bad child");
  }
  for (uint64_t n = 0; n < nodes; ++n)
    if (std::all_of(&v.child_[n * uint64_t(v.branching_)], &v.child_[(n + 1) * uint64_t(v.branching_)],
                    [](int32_t c) { return c == kNoChild; }))
      malformed(what, "node " + std::to_string(n) + " has no children");
  v.norms_ = centreNorms(v.centres_, v.step_);
  v.indexWords();
  return v;
}

}  // namespace jaguar
