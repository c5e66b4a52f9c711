#include "pipeline/vocabulary.hpp"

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

namespace jaguar {
namespace {

static_assert(std::endian::native == std::endian::little);

constexpr int kDims = 128;
constexpr int32_t kNoChild = std::numeric_limits<int32_t>::min();
constexpr char kVocabularyMagic[8] = {'J', 'A', 'G', 'U', 'A', 'R', 'V', 'B'};
constexpr char kInvertedMagic[8] = {'J', 'A', 'G', 'U', 'A', 'R', 'I', 'F'};
constexpr uint32_t kFormatVersion = 1;
constexpr uint32_t kInvertedVersion = 2;  // 2: one posting per feature (row, feature)

using Matrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vector128 = Eigen::Matrix<float, kDims, 1>;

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

void CheckedVoteOptions::check() const {
  if (!(max_distance > 0 && max_distance <= 1024))
    throw std::invalid_argument("CheckedVoteOptions::max_distance must lie in (0, 1024]");
  if (max_postings < 1) throw std::invalid_argument("CheckedVoteOptions::max_postings must be >= 1");
  if (rerank < 1) throw std::invalid_argument("CheckedVoteOptions::rerank must be >= 1");
  if (spatial < 0) throw std::invalid_argument("CheckedVoteOptions::spatial must be >= 0");
  if (spatial_iterations < 1)
    throw std::invalid_argument("CheckedVoteOptions::spatial_iterations must be >= 1");
  if (angle_bins < 1 || angle_bins > 360)
    throw std::invalid_argument("CheckedVoteOptions::angle_bins must lie in [1, 360]");
  if (!(scale_step > 0) || !(scale_range >= scale_step) || scale_range / scale_step > 64)
    throw std::invalid_argument(
        "CheckedVoteOptions: scale_step must be > 0 and scale_range in [scale_step, 64 x scale_step]");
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
    v.owned_.resize(size_t(nodes) * size_t(b) * kDims, 0.0f);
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
        std::memcpy(&v.owned_[slot * kDims], splits[t].centres.row(c).data(), kDims * sizeof(float));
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
  v.owned_.resize(size_t(nodes) * size_t(b) * kDims, 0.0f);
  v.centres_ = v.owned_;
  v.child_.resize(size_t(nodes) * size_t(b), kNoChild);
  v.norms_.resize(v.child_.size());
  for (size_t s = 0; s < v.child_.size(); ++s)
    v.norms_[s] = Eigen::Map<const Vector128>(&v.centres_[s * kDims]).squaredNorm();
  return v;
}

void Vocabulary::quantize(const cv::Mat& descriptors, uint32_t* words, int alternatives) const {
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
          const Eigen::Map<const Vector128> q(v);
          int32_t node = 0;
          for (;;) {
            const size_t first = size_t(node) * size_t(branching_);
            size_t best = first;
            float best_d = std::numeric_limits<float>::infinity();
            leaves.clear();
            for (size_t s = first; s < first + size_t(branching_); ++s) {
              if (child_[s] == kNoChild) continue;
              const float d = norms_[s] - 2 * q.dot(Eigen::Map<const Vector128>(&centres_[s * kDims]));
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
            break;
          }
        }
      },
      2048);
}

std::vector<uint32_t> Vocabulary::quantize(const cv::Mat& descriptors, int alternatives) const {
  std::vector<uint32_t> w(size_t(std::max(descriptors.rows, 0)) * size_t(std::max(alternatives, 1)));
  if (!w.empty()) quantize(descriptors, w.data(), alternatives);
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
  b.put(uint32_t(0));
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
  const uint64_t slots = nodes * uint64_t(v.branching_);
  if (nodes < 1 || v.words_ < 1 || slots > (uint64_t(1) << 31))
    malformed(what, std::to_string(nodes) + " nodes and " + std::to_string(v.words_) + " words");
  if (bytes.size() != kHead + slots * (kDims * 4 + 4))
    malformed(what, std::to_string(bytes.size()) + " bytes for " + std::to_string(nodes) + " nodes");
  const uint8_t* centres = bytes.data() + kHead;
  if (borrow && reinterpret_cast<uintptr_t>(centres) % alignof(float) == 0) {
    v.centres_ = {reinterpret_cast<const float*>(centres), slots * kDims};
  } else {
    v.owned_.resize(slots * kDims);
    std::memcpy(v.owned_.data(), centres, v.owned_.size() * 4);
    v.centres_ = v.owned_;
  }
  v.child_.resize(slots);
  std::memcpy(v.child_.data(), centres + slots * kDims * 4, v.child_.size() * 4);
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
  v.norms_.resize(slots);
  for (size_t s = 0; s < slots; ++s) {
    v.norms_[s] = Eigen::Map<const Vector128>(&v.centres_[s * kDims]).squaredNorm();
    if (!std::isfinite(v.norms_[s])) malformed(what, "a centre is not finite");
  }
  return v;
}

// ---------------------------------------------------------------------------------------
// InvertedFile

namespace {

constexpr size_t kInvertedHead = 40;

struct InvertedLayout {
  uint64_t idf, inverse_norm, offsets, postings, end;
  InvertedLayout(uint32_t words, uint64_t rows, uint64_t postings_count) {
    const auto a8 = [](uint64_t n) { return (n + 7) / 8 * 8; };
    idf = kInvertedHead;
    inverse_norm = idf + a8(uint64_t(words) * 4);
    offsets = inverse_norm + a8(rows * 4);
    postings = offsets + (uint64_t(words) + 1) * 8;
    end = postings + postings_count * 8;
  }
};

}  // namespace

std::vector<uint8_t> InvertedFile::build(uint32_t vocabulary_words,
                                         const std::vector<std::span<const uint32_t>>& rows) {
  if (vocabulary_words < 1) throw std::invalid_argument("InvertedFile::build: an empty vocabulary");
  uint64_t postings = 0;
  for (const auto& r : rows) postings += r.size();
  if (postings >= (uint64_t(1) << 32) || rows.size() >= (uint64_t(1) << 32))
    throw std::invalid_argument("InvertedFile::build: more than 2^32 features or references");
  // Per word: the features holding it, and the references holding it (distinct rows).
  std::vector<uint64_t> per_word(vocabulary_words, 0), holders(vocabulary_words, 0);
  std::vector<uint32_t> last_row(vocabulary_words, UINT32_MAX);
  uint64_t nonempty = 0;
  for (size_t r = 0; r < rows.size(); ++r) {
    nonempty += !rows[r].empty();
    for (uint32_t w : rows[r]) {
      if (w >= vocabulary_words)
        throw std::invalid_argument("InvertedFile::build: row " + std::to_string(r) + " has word " +
                                    std::to_string(w) + " of a " + std::to_string(vocabulary_words) +
                                    "-word vocabulary");
      ++per_word[w];
      if (last_row[w] != uint32_t(r)) last_row[w] = uint32_t(r), ++holders[w];
    }
  }
  const InvertedLayout at(vocabulary_words, rows.size(), postings);
  std::vector<uint8_t> out(at.end, 0);
  std::memcpy(out.data(), kInvertedMagic, 8);
  const uint32_t version = kInvertedVersion;
  const uint64_t row_count = rows.size();
  std::memcpy(out.data() + 8, &version, 4);
  std::memcpy(out.data() + 12, &vocabulary_words, 4);
  std::memcpy(out.data() + 16, &row_count, 8);
  std::memcpy(out.data() + 24, &postings, 8);
  auto* idf = reinterpret_cast<float*>(out.data() + at.idf);
  auto* inverse_norm = reinterpret_cast<float*>(out.data() + at.inverse_norm);
  auto* offsets = reinterpret_cast<uint64_t*>(out.data() + at.offsets);
  auto* list = reinterpret_cast<Posting*>(out.data() + at.postings);
  for (uint32_t w = 0; w < vocabulary_words; ++w) {
    idf[w] = holders[w] > 0 ? float(std::log(double(nonempty) / double(holders[w]))) : 0.0f;
    offsets[w + 1] = offsets[w] + per_word[w];
  }
  // Postings in row order, then feature order, within each word; each row's tf-idf norm.
  std::vector<uint64_t> fill(offsets, offsets + vocabulary_words);
  std::vector<uint32_t> sorted;
  for (size_t r = 0; r < rows.size(); ++r) {
    for (size_t f = 0; f < rows[r].size(); ++f) list[fill[rows[r][f]]++] = {uint32_t(r), uint32_t(f)};
    sorted.assign(rows[r].begin(), rows[r].end());
    std::sort(sorted.begin(), sorted.end());
    double norm2 = 0;
    for (size_t i = 0; i < sorted.size();) {
      size_t j = i;
      while (j < sorted.size() && sorted[j] == sorted[i]) ++j;
      const double x = double(j - i) * double(idf[sorted[i]]);
      norm2 += x * x;
      i = j;
    }
    inverse_norm[r] = norm2 > 0 ? float(1.0 / std::sqrt(norm2)) : 0.0f;
  }
  return out;
}

InvertedFile InvertedFile::borrow(std::span<const uint8_t> bytes) {
  const char* what = "inverted file";
  if (bytes.size() < kInvertedHead)
    malformed(what, "truncated header (" + std::to_string(bytes.size()) + " bytes)");
  if (reinterpret_cast<uintptr_t>(bytes.data()) % 8 != 0) malformed(what, "not at an 8-byte boundary");
  if (std::memcmp(bytes.data(), kInvertedMagic, 8) != 0) malformed(what, "bad magic (not an inverted file)");
  uint32_t version = 0;
  uint64_t postings = 0;
  InvertedFile f;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&f.words_, bytes.data() + 12, 4);
  std::memcpy(&f.rows_, bytes.data() + 16, 8);
  std::memcpy(&postings, bytes.data() + 24, 8);
  if (version != kInvertedVersion)
    malformed(what, "format version " + std::to_string(version) + ", this build reads " +
                        std::to_string(kInvertedVersion) + " (jaguar-index vocab rebuilds it)");
  if (f.words_ < 1 || f.rows_ > (uint64_t(1) << 32) || postings > bytes.size())
    malformed(what, "implausible counts");
  const InvertedLayout at(f.words_, f.rows_, postings);
  if (at.end != bytes.size())
    malformed(what, std::to_string(bytes.size()) + " bytes, expected " + std::to_string(at.end));
  f.idf_ = reinterpret_cast<const float*>(bytes.data() + at.idf);
  f.inverse_norm_ = reinterpret_cast<const float*>(bytes.data() + at.inverse_norm);
  f.offsets_ = reinterpret_cast<const uint64_t*>(bytes.data() + at.offsets);
  f.postings_ = reinterpret_cast<const Posting*>(bytes.data() + at.postings);
  if (f.offsets_[0] != 0 || f.offsets_[f.words_] != postings) malformed(what, "bad posting offsets");
  for (uint32_t w = 0; w < f.words_; ++w)
    if (f.offsets_[w + 1] < f.offsets_[w]) malformed(what, "bad posting offsets");
  for (uint64_t p = 0; p < postings; ++p)
    if (f.postings_[p].row >= f.rows_)
      malformed(what, "a posting names row " + std::to_string(f.postings_[p].row));
  return f;
}

namespace {

// Higher score first, ties to the lower row.
bool better(const VoteHit& a, const VoteHit& b) {
  return a.score != b.score ? a.score > b.score : a.row < b.row;
}

std::vector<VoteHit> best(const std::vector<float>& score, int k) {
  std::vector<VoteHit> hits;
  for (size_t r = 0; r < score.size(); ++r)
    if (score[r] > 0) hits.push_back({uint32_t(r), score[r]});
  const size_t keep = std::min(hits.size(), size_t(k));
  std::partial_sort(hits.begin(), hits.begin() + keep, hits.end(), better);
  hits.resize(keep);
  return hits;
}

}  // namespace

void InvertedFile::checkWord(uint32_t word) const {
  if (word >= words_)
    throw std::invalid_argument("InvertedFile::search: word " + std::to_string(word) + " out of range");
}

std::vector<VoteHit> InvertedFile::search(std::span<const uint32_t> words, int k) const {
  if (k < 1) throw std::invalid_argument("InvertedFile::search: k must be >= 1");
  std::vector<uint32_t> w(words.begin(), words.end());
  std::sort(w.begin(), w.end());
  std::vector<float> score(rows_, 0.0f);
  double query_norm2 = 0;
  for (size_t i = 0; i < w.size();) {
    size_t j = i;
    while (j < w.size() && w[j] == w[i]) ++j;
    const uint32_t word = w[i];
    checkWord(word);
    const float q = float(j - i) * idf_[word];
    query_norm2 += double(q) * double(q);
    const float weight = q * idf_[word];
    if (weight > 0)  // one posting per reference feature: counts add up
      for (uint64_t p = offsets_[word]; p < offsets_[word + 1]; ++p) score[postings_[p].row] += weight;
    i = j;
  }
  if (query_norm2 <= 0) return {};
  const float inverse_query = float(1.0 / std::sqrt(query_norm2));
  for (uint64_t r = 0; r < rows_; ++r) score[r] *= inverse_norm_[r] * inverse_query;
  return best(score, k);
}

std::vector<VoteHit> InvertedFile::searchChecked(const cv::Mat& descriptors, std::span<const uint32_t> words,
                                                 int k, const DescriptorRows& reference,
                                                 const CheckedVoteOptions& options,
                                                 std::span<const Keypoint> keypoints,
                                                 const KeypointRows& reference_keypoints) const {
  options.check();
  if (k < 1) throw std::invalid_argument("InvertedFile::searchChecked: k must be >= 1");
  if (descriptors.rows > 0 && (descriptors.type() != CV_8U || descriptors.cols != kDims))
    throw std::invalid_argument("InvertedFile::searchChecked: descriptors must be N x 128 CV_8U");
  const size_t per = descriptors.rows > 0 ? words.size() / size_t(descriptors.rows) : 0;
  if (descriptors.rows > 0 && (per < 1 || per * size_t(descriptors.rows) != words.size()))
    throw std::invalid_argument("InvertedFile::searchChecked: a whole number of words per descriptor needed");
  const bool geometry = options.geometry && reference_keypoints && !keypoints.empty();
  if (geometry && keypoints.size() != size_t(descriptors.rows))
    throw std::invalid_argument("InvertedFile::searchChecked: one keypoint per descriptor row needed");
  const int max_d2 = int(options.max_distance * options.max_distance);
  struct Vote {
    uint32_t row, feature, query;
    float value;
  };
  // The frame's features in one range per core, each with its own arrays; the ranges' scores
  // and votes are then added in range order, so the result does not depend on timing.
  struct Part {
    std::vector<float> score;
    std::vector<Vote> votes;  // every counted vote, for the geometric re-ranking
  };
  std::map<int64_t, Part> parts;
  std::mutex mutex;
  parallelFor(
      descriptors.rows,
      [&](int64_t begin, int64_t end) {
        Part part;
        part.score.assign(rows_, 0.0f);
        std::vector<float> vote(rows_, 0.0f);  // this query feature's best vote per row
        std::vector<uint32_t> nearest;         // ... and the reference feature that gave it
        if (geometry) nearest.assign(rows_, 0);
        std::vector<uint32_t> touched;
        for (int64_t i = begin; i < end; ++i) {
          const uint8_t* q = descriptors.ptr<uint8_t>(int(i));
          touched.clear();
          for (size_t a = 0; a < per; ++a) {
            const uint32_t word = words[size_t(i) * per + a];
            checkWord(word);
            const float idf = idf_[word];
            if (idf <= 0 || offsets_[word + 1] - offsets_[word] > uint64_t(options.max_postings)) continue;
            for (uint64_t p = offsets_[word]; p < offsets_[word + 1]; ++p) {
              const Posting& post = postings_[p];
              const int d2 = squaredDistanceBytes(q, reference(post.row) + size_t(post.feature) * kDims);
              if (d2 >= max_d2) continue;
              const float v = idf * (1.0f - float(d2) / float(max_d2));
              if (vote[post.row] == 0) touched.push_back(post.row);
              if (v > vote[post.row]) {
                vote[post.row] = v;
                if (geometry) nearest[post.row] = post.feature;
              }
            }
          }
          for (uint32_t r : touched) {  // one vote per query feature and reference
            part.score[r] += vote[r];
            if (geometry) part.votes.push_back({r, nearest[r], uint32_t(i), vote[r]});
            vote[r] = 0;
          }
        }
        std::lock_guard lock(mutex);
        parts.emplace(begin, std::move(part));
      },
      64);
  std::vector<float> score(rows_, 0.0f);
  std::vector<Vote> votes;
  for (auto& [begin, part] : parts) {
    for (uint64_t r = 0; r < rows_; ++r) score[r] += part.score[r];
    votes.insert(votes.end(), part.votes.begin(), part.votes.end());
  }
  if (options.normalise)
    for (uint64_t r = 0; r < rows_; ++r) score[r] *= std::sqrt(inverse_norm_[r]);
  if (!geometry) return best(score, k);

  // Re-rank the best by their most consistent (rotation, scale) bin and its neighbours.
  std::vector<VoteHit> shortlist = best(score, std::max(k, options.rerank));
  std::vector<int32_t> slot(rows_, -1);
  for (size_t s = 0; s < shortlist.size(); ++s) slot[shortlist[s].row] = int32_t(s);
  const int A = options.angle_bins;
  const int S = 2 * int(std::ceil(options.scale_range / options.scale_step));
  std::vector<float> hist(shortlist.size() * size_t(A) * size_t(S), 0.0f);
  const float angle_step = 360.0f / float(A);
  for (const Vote& v : votes) {
    const int s = slot[v.row];
    if (s < 0) continue;
    const Keypoint& kq = keypoints[v.query];
    const Keypoint& kr = reference_keypoints(v.row)[v.feature];
    float turn = std::fmod(kq.angle - kr.angle, 360.0f);
    if (turn < 0) turn += 360.0f;
    const int ab = std::min(A - 1, int(turn / angle_step));
    const float change = kr.size > 0 && kq.size > 0 ? std::log2(kq.size / kr.size) : 0.0f;
    const int sb = std::clamp(int(std::floor((change + options.scale_range) / options.scale_step)), 0, S - 1);
    hist[(size_t(s) * A + ab) * S + sb] += v.value;
  }
  for (size_t s = 0; s < shortlist.size(); ++s) {
    const float* h = &hist[s * size_t(A) * size_t(S)];
    float top = 0;
    for (int a = 0; a < A; ++a)
      for (int b = 0; b < S; ++b) {
        float sum = 0;
        for (int da = -1; da <= 1; ++da) {
          if (A < 3 && da != 0) continue;  // fewer than three angle bins: no neighbours to add
          const int aa = (a + da + A) % A;
          for (int db = -1; db <= 1; ++db)
            if (b + db >= 0 && b + db < S) sum += h[aa * S + b + db];
        }
        top = std::max(top, sum);
      }
    const uint32_t r = shortlist[s].row;
    shortlist[s].score = options.normalise ? top * std::sqrt(inverse_norm_[r]) : top;
  }
  std::sort(shortlist.begin(), shortlist.end(), better);
  while (!shortlist.empty() && shortlist.back().score <= 0) shortlist.pop_back();
  if (options.spatial > 0 && !shortlist.empty()) {
    // `slot` again, now for the first n of the re-ranked order.
    const size_t n = std::min(shortlist.size(), size_t(options.spatial));
    for (const VoteHit& h : shortlist) slot[h.row] = -1;
    for (size_t s = 0; s < n; ++s) slot[shortlist[s].row] = int32_t(s);
    std::vector<std::vector<cv::Point2f>> from(n), to(n);
    for (const Vote& v : votes) {
      const int s = slot[v.row];
      if (s < 0) continue;
      const Keypoint& kq = keypoints[v.query];
      const Keypoint& kr = reference_keypoints(v.row)[v.feature];
      from[size_t(s)].push_back({kr.x, kr.y});
      to[size_t(s)].push_back({kq.x, kq.y});
    }
    std::vector<int> inliers(n, 0);
    parallelFor(
        int64_t(n),
        [&](int64_t b, int64_t e) {
          for (int64_t s = b; s < e; ++s) {
            if (from[size_t(s)].size() < 8) continue;
            std::vector<uint8_t> mask;
            const cv::Mat H = cv::findHomography(from[size_t(s)], to[size_t(s)], cv::RANSAC, 6.0, mask,
                                                 options.spatial_iterations);
            if (!H.empty()) inliers[size_t(s)] = cv::countNonZero(mask);
          }
        },
        1);
    // Most inliers first; ties keep the geometric order (the rows' slots before this sort).
    std::stable_sort(shortlist.begin(), shortlist.begin() + std::ptrdiff_t(n),
                     [&](const VoteHit& a, const VoteHit& b) {
                       return inliers[size_t(slot[a.row])] > inliers[size_t(slot[b.row])];
                     });
  }
  if (shortlist.size() > size_t(k)) shortlist.resize(size_t(k));
  return shortlist;
}

}  // namespace jaguar
