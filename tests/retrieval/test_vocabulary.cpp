#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <random>

#include "retrieval/inverted_file.hpp"
#include "retrieval/vocabulary.hpp"

namespace jaguar {
namespace {

// n descriptors around each of `prototypes` random SIFT-like prototypes (uint8, N x 128), row
// i belonging to prototype i % prototypes.
cv::Mat clusteredDescriptors(int prototypes, int n, uint64_t seed, int spread = 6) {
  std::mt19937_64 rng(seed);
  std::vector<std::vector<int>> proto(size_t(prototypes), std::vector<int>(128));
  for (auto& p : proto)
    for (int& v : p) v = int(rng() % 120);
  cv::Mat d(prototypes * n, 128, CV_8U);
  for (int i = 0; i < d.rows; ++i)
    for (int c = 0; c < 128; ++c) {
      const int noise = int(rng() % uint64_t(2 * spread + 1)) - spread;
      d.at<uint8_t>(i, c) = uint8_t(std::clamp(proto[size_t(i % prototypes)][size_t(c)] + noise, 0, 255));
    }
  return d;
}

VocabularyOptions smallTree(int branching, int depth) {
  VocabularyOptions o;
  o.branching = branching;
  o.depth = depth;
  o.max_samples = 100000;
  return o;
}

TEST(Vocabulary, SeparatedClustersGetOneWordEach) {
  const cv::Mat d = clusteredDescriptors(4, 50, 1);
  const Vocabulary v = Vocabulary::train(d, smallTree(4, 1));
  ASSERT_EQ(v.words(), 4u);
  const std::vector<uint32_t> w = v.quantize(d);
  std::vector<int> word_of(4, -1);
  for (int i = 0; i < d.rows; ++i) {
    int& expected = word_of[size_t(i % 4)];
    if (expected < 0) expected = int(w[size_t(i)]);
    EXPECT_EQ(int(w[size_t(i)]), expected) << "row " << i;
  }
  std::sort(word_of.begin(), word_of.end());
  EXPECT_EQ(std::unique(word_of.begin(), word_of.end()), word_of.end()) << "two clusters share a word";
}

TEST(Vocabulary, DeterministicAndSerialisable) {
  const cv::Mat d = clusteredDescriptors(30, 40, 2, 20);
  const VocabularyOptions o = smallTree(3, 4);
  const Vocabulary a = Vocabulary::train(d, o), b = Vocabulary::train(d, o);
  EXPECT_EQ(a.serialize(), b.serialize());
  EXPECT_GT(a.words(), 20u);
  EXPECT_LE(a.words(), 81u);  // 3^4
  const std::vector<uint8_t> bytes = a.serialize();
  const Vocabulary c = Vocabulary::deserialize(bytes), borrowed = Vocabulary::deserialize(bytes, true);
  EXPECT_EQ(c.serialize(), bytes);
  EXPECT_EQ(a.quantize(d), c.quantize(d));
  EXPECT_EQ(a.quantize(d), borrowed.quantize(d));
  // Float descriptors with the same values give the same words.
  cv::Mat f;
  d.convertTo(f, CV_32F);
  EXPECT_EQ(a.quantize(d), a.quantize(f));
  VocabularyOptions other = o;
  other.seed = 9;
  EXPECT_NE(Vocabulary::train(d, other).serialize(), bytes);
}

TEST(Vocabulary, RejectsBadInputAndBytes) {
  EXPECT_THROW(Vocabulary::train(clusteredDescriptors(1, 3, 3), smallTree(10, 2)), std::invalid_argument);
  EXPECT_THROW(Vocabulary::train(cv::Mat(20, 64, CV_8U, cv::Scalar(1)), smallTree(2, 2)),
               std::invalid_argument);
  EXPECT_THROW(smallTree(1, 2).check(), std::invalid_argument);
  EXPECT_THROW(smallTree(10, 9).check(), std::invalid_argument);
  const std::vector<uint8_t> good =
      Vocabulary::train(clusteredDescriptors(8, 10, 4), smallTree(2, 3)).serialize();
  std::vector<uint8_t> bad = good;
  bad[0] = 'X';
  EXPECT_THROW(Vocabulary::deserialize(bad), std::runtime_error);
  bad = good;
  bad.pop_back();
  EXPECT_THROW(Vocabulary::deserialize(bad), std::runtime_error);
  bad = good;
  // The last child slot pointing back at the root would make the descent loop.
  const int32_t loop = 0;
  std::memcpy(bad.data() + bad.size() - 4, &loop, 4);
  EXPECT_THROW(Vocabulary::deserialize(bad), std::runtime_error);
  bad = good;
  const float no_step = 0;  // the centres' step, in the header after the counts
  std::memcpy(bad.data() + 28, &no_step, 4);
  EXPECT_THROW(Vocabulary::deserialize(bad), std::runtime_error);
  // A vocabulary of an earlier build (version 1: float centres) names the way to a new one.
  bad = good;
  const uint32_t version1 = 1;
  std::memcpy(bad.data() + 8, &version1, 4);
  try {
    Vocabulary::deserialize(bad);
    ADD_FAILURE() << "a version 1 vocabulary was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("jaguar-index vocab"), std::string::npos) << e.what();
  }
}

TEST(Vocabulary, CentresAreBytesOfOneStepAndDescendAsTheirFloatsWould) {
  const cv::Mat d = clusteredDescriptors(40, 30, 5, 25);
  const Vocabulary v = Vocabulary::train(d, smallTree(4, 3));
  const uint64_t slots = v.children().size();
  EXPECT_EQ(v.centres().size(), slots * 128);  // a byte per component
  EXPECT_EQ(v.serialize().size(), 32 + slots * (128 + 4));
  // The step: the largest component is 255 (RootSIFT components lie in [0, 1]).
  EXPECT_GT(v.step(), 0.0f);
  EXPECT_LE(v.step(), 1.0f / 255.0f);
  EXPECT_EQ(*std::max_element(v.centres().begin(), v.centres().end()), 255);
  // The same descent by hand over the dequantised centres, in doubles: the words agree but
  // for near ties (a few in a thousand at most).
  const std::vector<uint32_t> words = v.quantize(d);
  int same = 0;
  for (int r = 0; r < d.rows; ++r) {
    double sum = 0;
    for (int c = 0; c < 128; ++c) sum += d.at<uint8_t>(r, c);
    std::vector<double> q(128);
    for (int c = 0; c < 128; ++c) q[size_t(c)] = std::sqrt(d.at<uint8_t>(r, c) / sum);
    int32_t node = 0;
    for (;;) {
      int64_t best = -1;
      double best_d = 1e30;
      for (int c = 0; c < v.branching(); ++c) {
        const size_t s = size_t(node) * size_t(v.branching()) + size_t(c);
        if (v.children()[s] == Vocabulary::kNoChild) continue;
        double dist = 0;
        for (int k = 0; k < 128; ++k) {
          const double diff = q[size_t(k)] - v.centres()[s * 128 + size_t(k)] * double(v.step());
          dist += diff * diff;
        }
        if (dist < best_d) best_d = dist, best = int64_t(s);
      }
      const int32_t child = v.children()[size_t(best)];
      if (child >= 0) {
        node = child;
        continue;
      }
      same += uint32_t(-(child + 1)) == words[size_t(r)];
      break;
    }
  }
  EXPECT_GE(same, d.rows * 997 / 1000) << same << " of " << d.rows;
}

TEST(InvertedFile, TfIdfCosineByHand) {
  // Rows: 0 = {w0, w0, w1}, 1 = {w1, w2}, 2 = {} (never returned). Two rows with words: idf(w0) =
  // idf(w2) = log 2, idf(w1) = log 1 = 0.
  const std::vector<uint32_t> r0 = {0, 0, 1}, r1 = {1, 2}, r2 = {};
  const std::vector<uint8_t> bytes = InvertedFile::build(3, {r0, r1, r2});
  const InvertedFile f = InvertedFile::borrow(bytes);
  EXPECT_EQ(f.rows(), 3u);
  EXPECT_EQ(f.words(), 3u);
  // {w0}: row 0's histogram (2 log2, 0, 0) is parallel to the query's: cosine 1.
  std::vector<VoteHit> hits = f.search(std::vector<uint32_t>{0}, 5);
  ASSERT_EQ(hits.size(), 1u);
  EXPECT_EQ(hits[0].row, 0u);
  EXPECT_NEAR(hits[0].score, 1.0f, 1e-6f);
  // {w0, w2}: both rows at cosine 1/sqrt(2); the tie goes to the lower row.
  hits = f.search(std::vector<uint32_t>{2, 0}, 5);
  ASSERT_EQ(hits.size(), 2u);
  EXPECT_EQ(hits[0].row, 0u);
  EXPECT_EQ(hits[1].row, 1u);
  EXPECT_NEAR(hits[0].score, 1 / std::sqrt(2.0f), 1e-6f);
  EXPECT_NEAR(hits[1].score, 1 / std::sqrt(2.0f), 1e-6f);
  EXPECT_EQ(f.search(std::vector<uint32_t>{2, 0}, 1).size(), 1u);
  // w1 is in every row with words: no evidence.
  EXPECT_TRUE(f.search(std::vector<uint32_t>{1, 1}, 5).empty());
  EXPECT_TRUE(f.search(std::vector<uint32_t>{}, 5).empty());
  EXPECT_THROW(f.search(std::vector<uint32_t>{3}, 5), std::invalid_argument);
  EXPECT_THROW(f.search(std::vector<uint32_t>{0}, 0), std::invalid_argument);
  EXPECT_THROW(InvertedFile::build(2, {r0, r1}), std::invalid_argument);  // w2 >= 2 words
}

TEST(InvertedFile, CheckedVotesNeedNearDescriptors) {
  // Row 0: features A (word 0) and B (word 1); row 1: C near A (word 0); row 2: word 2 only, so
  // that word 0 (in two of three rows) has idf log 1.5.
  const cv::Mat a(1, 128, CV_8U, cv::Scalar(10)), b(1, 128, CV_8U, cv::Scalar(100));
  cv::Mat c = a.clone();
  for (int i = 0; i < 4; ++i) c.at<uint8_t>(0, i) = 15;  // squared distance 100 from A
  cv::Mat row0;
  cv::vconcat(a, b, row0);
  const cv::Mat row2(1, 128, CV_8U, cv::Scalar(50));
  const std::vector<const cv::Mat*> refs = {&row0, &c, &row2};
  const std::vector<uint32_t> w0 = {0, 1}, w1 = {0}, w2 = {2};
  const std::vector<uint8_t> bytes = InvertedFile::build(3, {w0, w1, w2});
  const InvertedFile f = InvertedFile::borrow(bytes);
  const DescriptorRows lookup = [&](uint32_t row) { return refs[row]->ptr<uint8_t>(0); };
  CheckedVoteOptions o;
  o.normalise = false;
  const float idf0 = std::log(1.5f), max2 = o.max_distance * o.max_distance;

  std::vector<VoteHit> hits = f.searchChecked(a, std::vector<uint32_t>{0}, 5, lookup, o);
  ASSERT_EQ(hits.size(), 2u);
  EXPECT_EQ(hits[0].row, 0u);
  EXPECT_NEAR(hits[0].score, idf0, 1e-5f);
  EXPECT_EQ(hits[1].row, 1u);
  EXPECT_NEAR(hits[1].score, idf0 * (1 - 100 / max2), 1e-5f);
  // A frame feature far from every reference feature in its word votes for nothing.
  const cv::Mat far(1, 128, CV_8U, cv::Scalar(200));
  EXPECT_TRUE(f.searchChecked(far, std::vector<uint32_t>{0}, 5, lookup, o).empty());
  // One feature looked up in the same word twice still votes once per reference; two features
  // vote twice.
  hits = f.searchChecked(a, std::vector<uint32_t>{0, 0}, 5, lookup, o);
  EXPECT_NEAR(hits[0].score, idf0, 1e-5f);
  cv::Mat two;
  cv::vconcat(a, a, two);
  hits = f.searchChecked(two, std::vector<uint32_t>{0, 0}, 5, lookup, o);
  EXPECT_NEAR(hits[0].score, 2 * idf0, 1e-5f);
  EXPECT_THROW(f.searchChecked(two, std::vector<uint32_t>{0, 0, 0}, 5, lookup, o), std::invalid_argument);
  EXPECT_THROW(f.searchChecked(a, std::vector<uint32_t>{7}, 5, lookup, o), std::invalid_argument);
}

TEST(Vocabulary, SignaturesTellNearFromFarWithinAWord) {
  // The projection signatureOf stands for, written out: the Walsh-Hadamard row b of 64 over
  // both halves of the residual, times the signs, over sqrt(128). Its rows are orthonormal.
  const std::span<const float> signs = Vocabulary::signatureSigns();
  ASSERT_EQ(signs.size(), 128u);
  std::vector<float> p(size_t(kSignatureBits) * 128);
  for (int b = 0; b < kSignatureBits; ++b)
    for (int k = 0; k < kSignatureBits; ++k) {
      const float h = (std::popcount(uint32_t(b & k)) & 1) ? -1.0f : 1.0f;
      p[size_t(b) * 128 + size_t(k)] = h * signs[size_t(k)] / std::sqrt(128.0f);
      p[size_t(b) * 128 + size_t(k) + 64] = h * signs[size_t(k) + 64] / std::sqrt(128.0f);
    }
  for (int a = 0; a < kSignatureBits; a += 7)
    for (int b = a; b < kSignatureBits; b += 5) {
      double dot = 0;
      for (int i = 0; i < 128; ++i) dot += double(p[size_t(a) * 128 + i]) * p[size_t(b) * 128 + i];
      EXPECT_NEAR(dot, a == b ? 1.0 : 0.0, 1e-5) << a << " . " << b;
    }
  // The fast transform gives the projection's signs (where a dot product is not within
  // rounding of zero).
  std::mt19937_64 draw(5);
  for (int t = 0; t < 50; ++t) {
    float r[128];
    for (float& x : r) x = float(int(draw() % 2001) - 1000) / 5000.0f;
    const uint64_t bits = Vocabulary::signatureOf(r);
    for (int b = 0; b < kSignatureBits; ++b) {
      double dot = 0;
      for (int i = 0; i < 128; ++i) dot += double(p[size_t(b) * 128 + i]) * r[i];
      if (std::abs(dot) > 1e-5) {
        EXPECT_EQ((bits >> b) & 1, dot > 0 ? 1u : 0u) << "residual " << t << ", bit " << b;
      }
    }
  }
  const cv::Mat d = clusteredDescriptors(8, 200, 3, 30);
  const Vocabulary v = Vocabulary::train(d, smallTree(8, 1));
  const std::vector<uint32_t> words = v.quantize(d);
  const std::vector<uint64_t> sig = v.signatures(d, words);
  ASSERT_EQ(sig.size(), size_t(d.rows));
  std::vector<uint64_t> from_descent;
  EXPECT_EQ(v.quantize(d, 1, &from_descent), words);
  EXPECT_EQ(from_descent, sig);  // the descent's own, as signatures() of its words
  EXPECT_EQ(v.signatures(d, words), sig);
  // A descriptor nudged a little keeps most bits; another of its word (another draw of the
  // noise around the prototype) differs in about half.
  cv::Mat nudged = d.clone();
  std::mt19937_64 rng(9);
  for (int i = 0; i < nudged.rows; ++i)
    for (int c = 0; c < 128; ++c)
      nudged.at<uint8_t>(i, c) = uint8_t(std::clamp(int(d.at<uint8_t>(i, c)) + int(rng() % 5) - 2, 0, 255));
  const std::vector<uint64_t> near = v.signatures(nudged, words);
  double near_bits = 0, other_bits = 0;
  for (int i = 0; i + 8 < d.rows; ++i) {
    near_bits += std::popcount(sig[size_t(i)] ^ near[size_t(i)]);
    other_bits += std::popcount(sig[size_t(i)] ^ sig[size_t(i) + 8]);  // row i + 8: the same prototype
  }
  near_bits /= d.rows - 8;
  other_bits /= d.rows - 8;
  EXPECT_LT(near_bits, 8);
  EXPECT_GT(other_bits, 20);
  EXPECT_THROW(v.signatures(d, std::span<const uint32_t>(words).first(3)), std::invalid_argument);
  std::vector<uint32_t> bad = words;
  bad[0] = v.words();
  EXPECT_THROW(v.signatures(d, bad), std::invalid_argument);
}

TEST(InvertedFile, SignaturesCheckTheVotesWhereGiven) {
  // Row 0 holds feature A, row 1 feature C; both in word 0. The frame's feature has A's
  // signature: row 0 votes at distance 0; row 1's signature differs in 5 bits (votes up to
  // max_hamming 5, not 4). The descriptors are far apart, so without signatures neither votes.
  const cv::Mat a(1, 128, CV_8U, cv::Scalar(10)), c(1, 128, CV_8U, cv::Scalar(250));
  const cv::Mat row2(1, 128, CV_8U, cv::Scalar(50));
  const std::vector<const cv::Mat*> refs = {&a, &c, &row2};
  const std::vector<uint32_t> w0 = {0}, w1 = {0}, w2 = {2};
  const std::vector<uint8_t> bytes = InvertedFile::build(3, {w0, w1, w2});
  const InvertedFile f = InvertedFile::borrow(bytes);
  const DescriptorRows lookup = [&](uint32_t row) { return refs[row]->ptr<uint8_t>(0); };
  const std::vector<uint64_t> s0 = {0xF0F0F0F0F0F0F0F0ull}, s1 = {s0[0] ^ 0x1Full}, s2 = {0};
  const std::vector<const std::vector<uint64_t>*> sigs = {&s0, &s1, &s2};
  const SignatureRows signatures = [&](uint32_t row) { return sigs[row]->data(); };
  CheckedVoteOptions o;
  o.max_distance = 100;
  o.max_hamming = 5;
  const std::vector<uint32_t> words = {0};
  const cv::Mat frame(1, 128, CV_8U, cv::Scalar(100));  // far from A and C
  std::vector<CheckedVote> votes = f.checkedVotes(frame, words, lookup, o, s0, signatures);
  ASSERT_EQ(votes.size(), 2u);
  EXPECT_EQ(votes[0].row, 0u);
  EXPECT_EQ(votes[1].row, 1u);
  const float idf0 = std::log(1.5f);
  EXPECT_NEAR(votes[0].value, idf0, 1e-5f);
  EXPECT_NEAR(votes[1].value, idf0 * (1 - 25.0f / 36.0f), 1e-5f);
  o.max_hamming = 4;
  EXPECT_EQ(f.checkedVotes(frame, words, lookup, o, s0, signatures).size(), 1u);
  o.signatures = false;  // the descriptors: too far
  EXPECT_TRUE(f.checkedVotes(frame, words, lookup, o, s0, signatures).empty());
  o.signatures = true;
  EXPECT_THROW(f.checkedVotes(frame, words, lookup, o, {}, signatures), std::invalid_argument);
  o.max_hamming = 65;
  EXPECT_THROW(f.checkedVotes(frame, words, lookup, o, s0, signatures), std::invalid_argument);
}

TEST(InvertedFile, GeometryRanksConsistentVotesFirst) {
  // Rows 0 and 1 hold the same four descriptors (words 0..3): the checked votes tie. The
  // frame's keypoints are row 1's turned by 358 degrees (across the 0/360 wrap for two of
  // them) and scaled by 2, while row 0's keypoints point every which way at other scales.
  cv::Mat d(4, 128, CV_8U);
  for (int i = 0; i < 4; ++i) d.row(i).setTo(cv::Scalar(20 + 40 * i));
  const cv::Mat other(1, 128, CV_8U, cv::Scalar(250));
  const std::vector<const cv::Mat*> refs = {&d, &d, &other};
  const std::vector<uint32_t> w = {0, 1, 2, 3}, w2 = {9};
  const std::vector<uint8_t> bytes = InvertedFile::build(10, {w, w, w2});
  const InvertedFile f = InvertedFile::borrow(bytes);
  const DescriptorRows lookup = [&](uint32_t row) { return refs[row]->ptr<uint8_t>(0); };
  std::vector<Keypoint> scattered(4), aligned(4), frame(4), none(1);
  for (int i = 0; i < 4; ++i) {
    aligned[i].angle = 1.0f + 100.0f * i;
    aligned[i].size = 3.0f + i;
    frame[i].angle = std::fmod(aligned[i].angle + 358.0f, 360.0f);
    frame[i].size = 2 * aligned[i].size;
    scattered[i].angle = std::fmod(frame[i].angle + 360.0f - 90.0f * i, 360.0f);  // turns 0, 90, 180, 270
    scattered[i].size = 3.0f;
  }
  const std::vector<const std::vector<Keypoint>*> points = {&scattered, &aligned, &none};
  const KeypointRows keypoints = [&](uint32_t row) { return points[row]->data(); };
  CheckedVoteOptions o;
  o.normalise = false;
  const float idf = std::log(1.5f);

  std::vector<VoteHit> hits = f.searchChecked(d, w, 5, lookup, o);  // no keypoints: no re-ranking
  ASSERT_EQ(hits.size(), 2u);
  EXPECT_EQ(hits[0].row, 0u);
  EXPECT_NEAR(hits[0].score, 4 * idf, 1e-5f);
  EXPECT_NEAR(hits[1].score, 4 * idf, 1e-5f);

  hits = f.searchChecked(d, w, 5, lookup, o, frame, keypoints);
  ASSERT_EQ(hits.size(), 2u);
  EXPECT_EQ(hits[0].row, 1u);
  EXPECT_NEAR(hits[0].score, 4 * idf, 1e-5f);  // all four in one bin
  EXPECT_EQ(hits[1].row, 0u);
  EXPECT_NEAR(hits[1].score, idf, 1e-5f);  // 90 degrees apart: no two in neighbouring bins

  o.geometry = false;
  EXPECT_EQ(f.searchChecked(d, w, 5, lookup, o, frame, keypoints)[0].row, 0u);
  o.geometry = true;
  EXPECT_THROW(f.searchChecked(d, w, 5, lookup, o, std::span(frame).first(3), keypoints),
               std::invalid_argument);
  o.angle_bins = 0;
  EXPECT_THROW(f.searchChecked(d, w, 5, lookup, o, frame, keypoints), std::invalid_argument);
}

// Two rows hold the same twelve descriptors (words 0..11) and keypoints of the same angle and
// size, so votes and geometric bins tie and the lower row comes first; only row 1's keypoints
// lie where a homography (here a scale and shift) puts the frame's. The spatial re-ranking
// puts row 1 first.
TEST(InvertedFile, SpatialRerankingPrefersVotesAHomographyExplains) {
  const int n = 12;
  cv::Mat d(n, 128, CV_8U);
  for (int i = 0; i < n; ++i) d.row(i).setTo(cv::Scalar(10 + 20 * i));
  std::vector<uint32_t> w(n);
  for (int i = 0; i < n; ++i) w[size_t(i)] = uint32_t(i);
  const cv::Mat other(1, 128, CV_8U, cv::Scalar(250));  // a third row, so that the words' idf > 0
  const std::vector<uint32_t> w_other = {uint32_t(n)};
  const std::vector<uint8_t> bytes = InvertedFile::build(uint32_t(n + 1), {w, w, w_other});
  const InvertedFile f = InvertedFile::borrow(bytes);
  const DescriptorRows lookup = [&](uint32_t row) { return (row < 2 ? d : other).ptr<uint8_t>(0); };
  std::vector<Keypoint> frame(n), scrambled(n), mapped(n), none(1);
  cv::RNG rng(5);
  for (int i = 0; i < n; ++i) {
    frame[size_t(i)] = {rng.uniform(20.0f, 380.0f), rng.uniform(20.0f, 500.0f), 4.0f, 30.0f, 1.0f, 0};
    mapped[size_t(i)] = frame[size_t(i)];
    mapped[size_t(i)].x = (frame[size_t(i)].x - 40.0f) / 0.8f;  // frame = 0.8 x reference + 40
    mapped[size_t(i)].y = (frame[size_t(i)].y - 10.0f) / 0.8f;
    scrambled[size_t(i)] = mapped[size_t(i)];
    scrambled[size_t(i)].x = rng.uniform(0.0f, 400.0f);
    scrambled[size_t(i)].y = rng.uniform(0.0f, 500.0f);
  }
  const std::vector<const std::vector<Keypoint>*> points = {&scrambled, &mapped, &none};
  const KeypointRows keypoints = [&](uint32_t row) { return points[row]->data(); };
  CheckedVoteOptions o;
  EXPECT_GT(o.spatial, 0);  // on by default
  o.spatial = 0;
  std::vector<VoteHit> hits = f.searchChecked(d, w, 2, lookup, o, frame, keypoints);
  ASSERT_EQ(hits.size(), 2u);
  EXPECT_EQ(hits[0].row, 0u);  // the tie, without it
  o.spatial = 2;
  hits = f.searchChecked(d, w, 2, lookup, o, frame, keypoints);
  ASSERT_EQ(hits.size(), 2u);
  EXPECT_EQ(hits[0].row, 1u);
  EXPECT_EQ(f.searchChecked(d, w, 1, lookup, o, frame, keypoints)[0].row, 1u);  // re-ranked before the cut
  o.spatial = -1;
  EXPECT_THROW(f.searchChecked(d, w, 2, lookup, o, frame, keypoints), std::invalid_argument);
}

TEST(Vocabulary, AlternativesStartWithTheNearestWord) {
  const cv::Mat d = clusteredDescriptors(30, 20, 5, 20);
  const Vocabulary v = Vocabulary::train(d, smallTree(4, 3));
  const std::vector<uint32_t> one = v.quantize(d), three = v.quantize(d, 3);
  ASSERT_EQ(three.size(), one.size() * 3);
  for (size_t i = 0; i < one.size(); ++i) {
    EXPECT_EQ(three[i * 3], one[i]);
    for (size_t a = 0; a < 3; ++a) EXPECT_LT(three[i * 3 + a], v.words());
  }
  EXPECT_THROW(v.quantize(d, 5), std::invalid_argument);  // more than the branching
}

TEST(InvertedFile, RejectsBadBytes) {
  const std::vector<uint32_t> r0 = {0, 1}, r1 = {1};
  const std::vector<uint8_t> good = InvertedFile::build(2, {r0, r1});
  std::vector<uint8_t> bad = good;
  bad[1] = 'x';
  EXPECT_THROW(InvertedFile::borrow(bad), std::runtime_error);
  bad = good;
  bad.resize(bad.size() - 8);
  EXPECT_THROW(InvertedFile::borrow(bad), std::runtime_error);
  bad = good;
  const uint32_t row = 7;  // the last posting names a row that does not exist
  std::memcpy(bad.data() + bad.size() - 8, &row, 4);
  EXPECT_THROW(InvertedFile::borrow(bad), std::runtime_error);
}

}  // namespace
}  // namespace jaguar
