#include "retrieval/inverted_file.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <mutex>
#include <random>
#include <stdexcept>
#include <string>

#include "pipeline/byte_writer.hpp"
#include "pipeline/parallel.hpp"

namespace jaguar {
namespace {

constexpr int kDims = 128;
constexpr char kInvertedMagic[8] = {'J', 'A', 'G', 'U', 'A', 'R', 'I', 'F'};
constexpr uint32_t kInvertedVersion = 2;  // 2: one posting per feature (row, feature)

[[noreturn]] void malformed(const char* what, const std::string& why) {
  throw std::runtime_error(std::string(what) + ": " + why);
}

}  // namespace

void CheckedVoteOptions::check() const {
  if (!(max_distance > 0 && max_distance <= 1024))
    throw std::invalid_argument("CheckedVoteOptions::max_distance must lie in (0, 1024]");
  if (max_hamming < 0 || max_hamming > 64)
    throw std::invalid_argument("CheckedVoteOptions::max_hamming must lie in [0, 64]");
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

// Each row's 1 / |tf-idf histogram|, rows on all cores: its words counted in a table of the
// vocabulary's size (no sort), summed in the order they first occur, the table cleared where
// touched.
void rowNorms(uint32_t vocabulary_words, const std::vector<std::span<const uint32_t>>& rows, const float* idf,
              float* inverse_norm) {
  parallelFor(
      int64_t(rows.size()),
      [&](int64_t r0, int64_t r1) {
        std::vector<uint32_t> count(vocabulary_words, 0), order;
        for (int64_t r = r0; r < r1; ++r) {
          order.clear();
          for (uint32_t w : rows[size_t(r)])
            if (count[w]++ == 0) order.push_back(w);
          double norm2 = 0;
          for (uint32_t w : order) {
            const double x = double(count[w]) * double(idf[w]);
            norm2 += x * x;
            count[w] = 0;
          }
          inverse_norm[r] = norm2 > 0 ? float(1.0 / std::sqrt(norm2)) : 0.0f;
        }
      },
      64);
}

// The header's fields.
void writeInvertedHead(std::vector<uint8_t>& out, uint32_t vocabulary_words, uint64_t row_count,
                       uint64_t postings) {
  std::memcpy(out.data(), kInvertedMagic, 8);
  const uint32_t version = kInvertedVersion;
  std::memcpy(out.data() + 8, &version, 4);
  std::memcpy(out.data() + 12, &vocabulary_words, 4);
  std::memcpy(out.data() + 16, &row_count, 8);
  std::memcpy(out.data() + 24, &postings, 8);
}

}  // namespace

std::vector<uint8_t> InvertedFile::build(uint32_t vocabulary_words,
                                         const std::vector<std::span<const uint32_t>>& rows) {
  if (vocabulary_words < 1) throw std::invalid_argument("InvertedFile::build: an empty vocabulary");
  return assemble(vocabulary_words, rows, nullptr, "InvertedFile::build");
}

std::vector<uint8_t> InvertedFile::extend(const InvertedFile& base,
                                          const std::vector<std::span<const uint32_t>>& rows) {
  if (rows.size() < base.rows_) throw std::invalid_argument("InvertedFile::extend: fewer rows than the base");
  return assemble(base.words_, rows, &base, "InvertedFile::extend");
}

std::vector<uint8_t> InvertedFile::assemble(uint32_t V, const std::vector<std::span<const uint32_t>>& rows,
                                            const InvertedFile* base, const char* who) {
  const uint64_t first = base ? base->rows_ : 0;
  // The base's postings of word w, kept as they are (null base: none).
  const auto kept = [&](uint32_t w) { return base ? base->offsets_[w + 1] - base->offsets_[w] : 0; };
  uint64_t postings = base ? base->offsets_[V] : 0;
  for (size_t r = first; r < rows.size(); ++r) postings += rows[r].size();
  if (postings >= (uint64_t(1) << 32) || rows.size() >= (uint64_t(1) << 32))
    throw std::invalid_argument(std::string(who) + ": more than 2^32 features or references");
  // Per word: the references holding it (distinct rows; the base's postings are in row order),
  // and the features of the rows after the base.
  std::vector<uint64_t> added(V, 0), holders(V, 0);
  if (base)
    for (uint32_t w = 0; w < V; ++w) {
      uint32_t last = UINT32_MAX;
      for (uint64_t p = base->offsets_[w]; p < base->offsets_[w + 1]; ++p)
        if (base->postings_[p].row != last) last = base->postings_[p].row, ++holders[w];
    }
  std::vector<uint32_t> last_row(V, UINT32_MAX);
  uint64_t nonempty = 0;
  for (size_t r = 0; r < rows.size(); ++r) nonempty += !rows[r].empty();
  for (size_t r = first; r < rows.size(); ++r)
    for (uint32_t w : rows[r]) {
      if (w >= V)
        throw std::invalid_argument(std::string(who) + ": row " + std::to_string(r) + " has word " +
                                    std::to_string(w) + " of a " + std::to_string(V) + "-word vocabulary");
      ++added[w];
      if (last_row[w] != uint32_t(r)) last_row[w] = uint32_t(r), ++holders[w];
    }
  const InvertedLayout at(V, rows.size(), postings);
  std::vector<uint8_t> out(at.end, 0);
  writeInvertedHead(out, V, rows.size(), postings);
  auto* idf = reinterpret_cast<float*>(out.data() + at.idf);
  auto* inverse_norm = reinterpret_cast<float*>(out.data() + at.inverse_norm);
  auto* offsets = reinterpret_cast<uint64_t*>(out.data() + at.offsets);
  auto* list = reinterpret_cast<Posting*>(out.data() + at.postings);
  // Postings in row order, then feature order, within each word: the base's copied, then the
  // later rows' filled in.
  std::vector<uint64_t> fill(V);
  for (uint32_t w = 0; w < V; ++w) {
    idf[w] = holders[w] > 0 ? float(std::log(double(nonempty) / double(holders[w]))) : 0.0f;
    offsets[w + 1] = offsets[w] + kept(w) + added[w];
    if (base) std::memcpy(list + offsets[w], base->postings_ + base->offsets_[w], kept(w) * sizeof(Posting));
    fill[w] = offsets[w] + kept(w);
  }
  for (size_t r = first; r < rows.size(); ++r)
    for (size_t f = 0; f < rows[r].size(); ++f) list[fill[rows[r][f]]++] = {uint32_t(r), uint32_t(f)};
  rowNorms(V, rows, idf, inverse_norm);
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

std::pair<uint64_t, uint64_t> InvertedFile::checkedRange(uint32_t word,
                                                         const CheckedVoteOptions& options) const {
  checkWord(word);
  const uint64_t first = offsets_[word], last = offsets_[word + 1];
  if (idf_[word] <= 0 || last - first > uint64_t(options.max_postings)) return {first, first};
  return {first, last};
}

float InvertedFile::voteValue(uint32_t word, int d2, const CheckedVoteOptions& options, bool hamming) const {
  const int max_d2 = options.maxSquaredDistance(hamming);
  return idf_[word] * (1.0f - float(d2) / float(max_d2));
}

std::vector<VoteHit> InvertedFile::searchChecked(const cv::Mat& descriptors, std::span<const uint32_t> words,
                                                 int k, const DescriptorRows& reference,
                                                 const CheckedVoteOptions& options,
                                                 std::span<const Keypoint> keypoints,
                                                 const KeypointRows& reference_keypoints,
                                                 HomographyRansac* spatial) const {
  if (options.geometry && reference_keypoints && !keypoints.empty() &&
      keypoints.size() != size_t(descriptors.rows))
    throw std::invalid_argument("InvertedFile::searchChecked: one keypoint per descriptor row needed");
  return rankVotes(checkedVotes(descriptors, words, reference, options), k, options, keypoints,
                   reference_keypoints, spatial);
}

std::vector<CheckedVote> InvertedFile::checkedVotes(const cv::Mat& descriptors,
                                                    std::span<const uint32_t> words,
                                                    const DescriptorRows& reference,
                                                    const CheckedVoteOptions& options,
                                                    std::span<const uint64_t> signatures,
                                                    const SignatureRows& reference_signatures) const {
  options.check();
  if (descriptors.rows > 0 && (descriptors.type() != CV_8U || descriptors.cols != kDims))
    throw std::invalid_argument("InvertedFile::searchChecked: descriptors must be N x 128 CV_8U");
  const size_t per = descriptors.rows > 0 ? words.size() / size_t(descriptors.rows) : 0;
  if (descriptors.rows > 0 && (per < 1 || per * size_t(descriptors.rows) != words.size()))
    throw std::invalid_argument("InvertedFile::searchChecked: a whole number of words per descriptor needed");
  const bool hamming = options.signatures && reference_signatures && per == 1 && descriptors.rows > 0;
  if (hamming && signatures.size() != size_t(descriptors.rows))
    throw std::invalid_argument("InvertedFile::checkedVotes: one signature per descriptor row needed");
  const int max_d2 = options.maxSquaredDistance(hamming);
  // The frame's features in one range per core, each with its own votes, joined in range order.
  std::map<int64_t, std::vector<CheckedVote>> parts;
  std::mutex mutex;
  parallelFor(
      descriptors.rows,
      [&](int64_t begin, int64_t end) {
        std::vector<CheckedVote> part;
        std::vector<float> vote(rows_, 0.0f);     // this query feature's best vote per row
        std::vector<uint32_t> nearest(rows_, 0);  // ... and the reference feature that gave it
        std::vector<uint32_t> touched;
        for (int64_t i = begin; i < end; ++i) {
          const uint8_t* q = descriptors.ptr<uint8_t>(int(i));
          touched.clear();
          for (size_t a = 0; a < per; ++a) {
            const uint32_t word = words[size_t(i) * per + a];
            const auto [first, last] = checkedRange(word, options);
            for (uint64_t p = first; p < last; ++p) {
              const Posting& post = postings_[p];
              int d2;
              if (hamming) {
                const int h =
                    std::popcount(signatures[size_t(i)] ^ reference_signatures(post.row)[post.feature]);
                d2 = h * h;
              } else {
                d2 = squaredDistanceBytes(q, reference(post.row) + size_t(post.feature) * kDims);
              }
              if (d2 >= max_d2) continue;
              const float v = voteValue(word, d2, options, hamming);
              if (vote[post.row] == 0) touched.push_back(post.row);
              if (v > vote[post.row]) {
                vote[post.row] = v;
                nearest[post.row] = post.feature;
              }
            }
          }
          std::sort(touched.begin(), touched.end());
          for (uint32_t r : touched) {  // one vote per query feature and reference
            part.push_back({r, nearest[r], uint32_t(i), vote[r]});
            vote[r] = 0;
          }
        }
        std::lock_guard lock(mutex);
        parts.emplace(begin, std::move(part));
      },
      64);
  std::vector<CheckedVote> votes;
  for (auto& [begin, part] : parts) votes.insert(votes.end(), part.begin(), part.end());
  return votes;
}

std::vector<VoteHit> InvertedFile::rankVotes(const std::vector<CheckedVote>& votes, int k,
                                             const CheckedVoteOptions& options,
                                             std::span<const Keypoint> keypoints,
                                             const KeypointRows& reference_keypoints,
                                             HomographyRansac* spatial) const {
  options.check();
  if (k < 1) throw std::invalid_argument("InvertedFile::searchChecked: k must be >= 1");
  const bool geometry = options.geometry && reference_keypoints && !keypoints.empty();
  using Vote = CheckedVote;
  std::vector<float> score(rows_, 0.0f);
  for (const Vote& v : votes) {
    if (v.row >= rows_ || (geometry && v.query >= keypoints.size()))
      throw std::invalid_argument("InvertedFile::rankVotes: a vote names row " + std::to_string(v.row) +
                                  " or frame feature " + std::to_string(v.query) + " out of range");
    score[v.row] += v.value;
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
    std::vector<std::vector<PointPair>> pairs(n);
    for (const Vote& v : votes) {
      const int s = slot[v.row];
      if (s < 0) continue;
      const Keypoint& kq = keypoints[v.query];
      const Keypoint& kr = reference_keypoints(v.row)[v.feature];
      pairs[size_t(s)].push_back({kr.x, kr.y, kq.x, kq.y});
    }
    PointPairSets sets;
    for (const std::vector<PointPair>& p : pairs) sets.add(p);
    HomographyRansacOptions fit;
    fit.hypotheses = options.spatial_iterations;
    fit.threshold_px = 6;
    fit.min_pairs = 8;
    CpuHomographyRansac cpu;
    const std::vector<int> inliers = (spatial ? *spatial : cpu).bestInliers(sets, fit);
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
