#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>
#include <set>
#include <thread>

#include "retrieval/lsh.hpp"
#include "retrieval/search.hpp"
#include "runtime/error.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// Fisher-vector-like unit vectors in groups (as jaguar-bench search makes them, smaller): a
// latent common + topic + group + spread * own noise, signed square root, L2 normalisation.
// Queries are noisy copies of random non-zero references. Every `zero_every`-th row is zero.
struct Clustered {
  RowMatrixF refs, queries;
};

void finishFisher(Eigen::Ref<Eigen::RowVectorXf> x) {
  x = x.array().sign() * x.array().abs().sqrt();
  if (x.squaredNorm() > 0) x.normalize();
}

Clustered clustered(int rows, int dims, int queries, uint64_t seed, int zero_every = 0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal;
  std::uniform_real_distribution<float> uniform;
  auto gaussian = [&](Eigen::Index n, Eigen::Index d) {
    RowMatrixF m(n, d);
    for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = normal(rng);
    return m;
  };
  const int groups = std::max(1, rows / 20), topics = std::max(4, groups / 10);
  const RowMatrixF common = gaussian(1, dims), topic = gaussian(topics, dims), group = gaussian(groups, dims);
  Clustered c;
  c.refs.resize(rows, dims);
  RowMatrixF latent(rows, dims);
  std::vector<int> nonzero;
  for (int r = 0; r < rows; ++r) {
    const int g = int(rng() % uint64_t(groups));
    const float spread = 0.25f + 0.35f * uniform(rng);
    latent.row(r) = common.row(0) + std::sqrt(0.3f) * topic.row(g % topics) + std::sqrt(0.7f) * group.row(g) +
                    spread * gaussian(1, dims);
    c.refs.row(r) = latent.row(r);
    finishFisher(c.refs.row(r));
    if (zero_every > 0 && r % zero_every == zero_every - 1)
      c.refs.row(r).setZero();
    else
      nonzero.push_back(r);
  }
  c.queries.resize(queries, dims);
  for (int q = 0; q < queries; ++q) {
    c.queries.row(q) = latent.row(nonzero[rng() % nonzero.size()]) + 0.3f * gaussian(1, dims);
    finishFisher(c.queries.row(q));
  }
  return c;
}

double trueDistance(const float* a, const float* b, int n) {
  double s = 0;
  for (int i = 0; i < n; ++i) s += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
  return s;
}

// The exact top-k of each query in double, ties to the lower row, zero rows skipped.
SearchResult bruteForce(const RowMatrixF& refs, const RowMatrixF& queries, int k) {
  SearchResult out;
  out.k = k;
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    std::vector<std::pair<double, int64_t>> all;
    for (Eigen::Index r = 0; r < refs.rows(); ++r)
      if (refs.row(r).squaredNorm() > 0)
        all.emplace_back(trueDistance(queries.row(q).data(), refs.row(r).data(), int(refs.cols())), r);
    std::sort(all.begin(), all.end());
    for (int j = 0; j < k; ++j) {
      out.rows.push_back(j < int(all.size()) ? all[size_t(j)].second : -1);
      out.distances.push_back(j < int(all.size()) ? float(all[size_t(j)].first) : kInf);
    }
  }
  return out;
}

// Same neighbours as `want` up to rounding: at every rank the distances agree within `rel`, and
// the row returned is at that distance (so rows may differ only where distances tie within
// rounding); rows are distinct, and -1 exactly where `want` has -1.
void expectSameNeighbours(const SearchResult& got, const SearchResult& want, const RowMatrixF& refs,
                          const RowMatrixF& queries, double rel) {
  ASSERT_EQ(got.k, want.k);
  ASSERT_EQ(got.rows.size(), want.rows.size());
  ASSERT_EQ(got.distances.size(), want.distances.size());
  int bad = 0;
  for (size_t q = 0; q < want.queries() && bad < 5; ++q) {
    std::set<int64_t> seen;
    for (int j = 0; j < want.k; ++j) {
      const int64_t g = got.row(q, j), w = want.row(q, j);
      const auto close = [&](double a, double b) { return std::abs(a - b) <= rel * std::max(b, 1e-3); };
      bool ok;
      if (w < 0) {
        ok = g == -1 && got.distance(q, j) == kInf;
      } else {
        ok = g >= 0 && g < refs.rows() && seen.insert(g).second && refs.row(g).squaredNorm() > 0 &&
             close(got.distance(q, j), want.distance(q, j)) &&
             close(trueDistance(queries.row(Eigen::Index(q)).data(), refs.row(g).data(), int(refs.cols())),
                   want.distance(q, j));
      }
      if (!ok) {
        ADD_FAILURE() << "query " << q << " rank " << j << ": got row " << g << " at " << got.distance(q, j)
                      << ", want row " << w << " at " << want.distance(q, j);
        ++bad;
      }
    }
  }
}

// Recall@1 and @k of `got` against `exact`.
std::pair<double, double> recall(const SearchResult& got, const SearchResult& exact) {
  double r1 = 0, rk = 0;
  for (size_t q = 0; q < exact.queries(); ++q) {
    r1 += got.row(q, 0) == exact.row(q, 0);
    std::set<int64_t> want(exact.rows.begin() + ptrdiff_t(q) * exact.k,
                           exact.rows.begin() + ptrdiff_t(q + 1) * exact.k);
    want.erase(-1);
    int hit = 0;
    for (int j = 0; j < got.k; ++j) hit += want.count(got.row(q, j)) > 0;
    rk += want.empty() ? 1.0 : double(hit) / double(want.size());
  }
  return {r1 / double(exact.queries()), rk / double(exact.queries())};
}

// Bytes at an 8-byte-aligned address, as a memory-mapped index file section is.
struct AlignedBytes {
  std::vector<uint64_t> words;
  size_t size = 0;
  explicit AlignedBytes(const std::vector<uint8_t>& bytes)
      : words((bytes.size() + 7) / 8), size(bytes.size()) {
    if (size) std::memcpy(words.data(), bytes.data(), size);
  }
  uint8_t* data() { return reinterpret_cast<uint8_t*>(words.data()); }
  std::span<const uint8_t> span() const { return {reinterpret_cast<const uint8_t*>(words.data()), size}; }
};

void expectIdentical(const SearchResult& a, const SearchResult& b) {
  EXPECT_EQ(a.k, b.k);
  EXPECT_EQ(a.rows, b.rows);
  EXPECT_EQ(a.distances, b.distances);
}

// ---------------------------------------------------------------------------------------
// Exact search on the CPU

TEST(SquaredDistance, MatchesDoubleAndIgnoresAlignment) {
  const auto v = test::randomFloats(2 * 1001 + 1, 3);
  const float d = squaredDistance(v.data(), v.data() + 1001, 1001);
  EXPECT_NEAR(d, trueDistance(v.data(), v.data() + 1001, 1001), 1e-5 * d);
  std::vector<float> a(v.begin(), v.begin() + 1001), b(v.begin() + 1001, v.begin() + 2002);
  std::vector<float> shifted(1002);
  std::copy(a.begin(), a.end(), shifted.begin() + 1);  // another alignment, the same sum
  EXPECT_EQ(squaredDistance(shifted.data() + 1, b.data(), 1001), d);
  EXPECT_EQ(squaredDistance(a.data(), b.data(), 0), 0.0f);
}

TEST(CpuExactSearch, AgreesWithDoubleBruteForce) {
  const Clustered c = clustered(700, 96, 40, 11, /*zero_every=*/50);
  CpuExactSearch exact(VectorSet::of(c.refs));
  for (int k : {1, 10, 64}) {
    SCOPED_TRACE(k);
    expectSameNeighbours(exact.search(c.queries, k), bruteForce(c.refs, c.queries, k), c.refs, c.queries,
                         1e-5);
  }
}

TEST(CpuExactSearch, NearDuplicatesOfALargeVectorRankExactly) {
  // Rows = one vector of norm ~300 plus tiny offsets: |q|^2 + |r|^2 - 2 q.r cancels to noise
  // in float here, so only the exact re-ranking can order them.
  const int dims = 300, rows = 200;
  const auto base = test::randomFloats(dims, 5, 10.0f, 20.0f);
  const auto offsets = test::randomFloats(size_t(rows + 3) * dims, 6, -1e-3f, 1e-3f);
  RowMatrixF refs(rows, dims), queries(3, dims);
  for (int r = 0; r < rows + 3; ++r)
    for (int d = 0; d < dims; ++d) {
      const float v = base[size_t(d)] + offsets[size_t(r) * dims + size_t(d)];
      (r < rows ? refs(r, d) : queries(r - rows, d)) = v;
    }
  CpuExactSearch exact(VectorSet::of(refs));
  expectSameNeighbours(exact.search(queries, 20), bruteForce(refs, queries, 20), refs, queries, 1e-4);
}

TEST(CpuExactSearch, TiesGoToTheLowerRow) {
  RowMatrixF refs(6, 8);
  refs.setZero();
  refs.row(1).setConstant(0.5f);
  refs.row(4) = refs.row(1);  // duplicates
  refs.row(2).setConstant(-0.5f);
  refs.row(5) = refs.row(2);
  refs.row(3).setConstant(0.25f);
  const RowMatrixF query = RowMatrixF::Zero(1, 8);  // equidistant from rows 1, 2, 4, 5
  const SearchResult r = CpuExactSearch(VectorSet::of(refs)).search(query, 5);
  EXPECT_EQ(r.rows, (std::vector<int64_t>{3, 1, 2, 4, 5}));
}

TEST(CpuExactSearch, ZeroRowsAreNeverReturnedAndMissingRowsAreMinusOne) {
  RowMatrixF refs = RowMatrixF::Zero(5, 4);
  refs.row(1) << 1, 0, 0, 0;
  refs.row(3) << 0, 1, 0, 0;
  refs.row(4) << 0, 0, 0.6f, 0.8f;
  RowMatrixF query(2, 4);
  query.row(0).setZero();  // nearer every zero row than any other
  query.row(1) << 0.1f, 0.1f, 0.1f, 0.1f;
  const SearchResult r = CpuExactSearch(VectorSet::of(refs)).search(query, 5);
  for (size_t q = 0; q < 2; ++q) {
    std::set<int64_t> found;
    for (int j = 0; j < 3; ++j) found.insert(r.row(q, j));
    EXPECT_EQ(found, (std::set<int64_t>{1, 3, 4}));
    for (int j = 3; j < 5; ++j) {
      EXPECT_EQ(r.row(q, j), -1);
      EXPECT_EQ(r.distance(q, j), kInf);
    }
  }
  EXPECT_EQ(r.distance(0, 0), 1.0f);
}

TEST(CpuExactSearch, RejectsBadArguments) {
  RowMatrixF refs = RowMatrixF::Ones(3, 4);
  CpuExactSearch exact(VectorSet::of(refs));
  EXPECT_THROW(exact.search(RowMatrixF::Ones(1, 4), 0), std::invalid_argument);
  EXPECT_THROW(exact.search(RowMatrixF::Ones(1, 5), 1), std::invalid_argument);
  RowMatrixF nan = RowMatrixF::Ones(2, 4);
  nan(1, 2) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(exact.search(nan, 1), std::invalid_argument);
  EXPECT_THROW(CpuExactSearch(VectorSet::of(nan)), std::invalid_argument);
  EXPECT_EQ(exact.search(RowMatrixF(0, 4), 3).rows.size(), 0u);
  RowMatrixF none(0, 4);
  const SearchResult empty = CpuExactSearch(VectorSet::of(none)).search(RowMatrixF::Ones(2, 4), 2);
  EXPECT_EQ(empty.rows, (std::vector<int64_t>(4, -1)));
}

// ---------------------------------------------------------------------------------------
// Exact search on the device

class VulkanExactSearchTest : public test::VulkanTest {};

TEST_F(VulkanExactSearchTest, MatchesCpuOnRandomSizes) {
  struct Case {
    int rows, dims, queries, k;
  };
  // Dims not a multiple of 4 exercise the padding; 1 and 3 queries the one-query kernel.
  for (const Case& t : {Case{1, 12, 1, 1}, Case{300, 37, 3, 10}, Case{2000, 256, 40, 10},
                        Case{500, 64, 17, 100}, Case{90, 16, 9, 256}}) {
    SCOPED_TRACE(testing::Message() << t.rows << " x " << t.dims << ", " << t.queries << " queries, k "
                                    << t.k);
    const Clustered c = clustered(t.rows, t.dims, t.queries, uint64_t(t.rows * 7 + t.k), 13);
    VulkanExactSearch vulkan(context(), VectorSet::of(c.refs));
    const SearchResult want = CpuExactSearch(VectorSet::of(c.refs)).search(c.queries, t.k);
    expectSameNeighbours(vulkan.search(c.queries, t.k), want, c.refs, c.queries, 1e-5);
  }
}

TEST_F(VulkanExactSearchTest, ChunkedRowsQueriesAndPiecesGiveTheSameResults) {
  const Clustered c = clustered(1500, 100, 70, 21, 37);
  const SearchResult want = CpuExactSearch(VectorSet::of(c.refs)).search(c.queries, 12);
  ExactSearchShape shape = ExactSearchShape::forDevice(context().device());
  // 128 KiB bindings: rows of 100 floats (400 bytes) in windows of 327, distances of 22 queries.
  shape.max_binding_bytes = 128 << 10;
  shape.target_workgroups = 4096;  // many pieces per query, merged
  shape.min_piece_rows = 50;
  for (uint32_t qpi : {1u, 4u}) {
    shape.queries_per_invocation = qpi;
    shape.rows_per_invocation = 5 - qpi;
    VulkanExactSearch vulkan(context(), VectorSet::of(c.refs), shape);
    expectSameNeighbours(vulkan.search(c.queries, 12), want, c.refs, c.queries, 1e-5);
    EXPECT_GT(vulkan.lastTimes().size(), 0u);
  }
}

TEST_F(VulkanExactSearchTest, TiesZeroRowsAndMissingRows) {
  RowMatrixF refs = RowMatrixF::Zero(7, 8);
  refs.row(1).setConstant(0.5f);
  refs.row(4) = refs.row(1);
  refs.row(2).setConstant(-0.5f);
  refs.row(6) = refs.row(2);
  VulkanExactSearch vulkan(context(), VectorSet::of(refs));
  const SearchResult r = vulkan.search(RowMatrixF::Zero(1, 8), 6);
  EXPECT_EQ(r.rows, (std::vector<int64_t>{1, 2, 4, 6, -1, -1}));
  EXPECT_EQ(r.distances, (std::vector<float>{2, 2, 2, 2, kInf, kInf}));
  EXPECT_THROW(vulkan.search(RowMatrixF::Zero(1, 8), VulkanExactSearch::kMaxK + 1), std::invalid_argument);
  EXPECT_THROW(vulkan.search(RowMatrixF::Zero(1, 9), 1), std::invalid_argument);
  RowMatrixF none = RowMatrixF::Zero(3, 8);
  EXPECT_EQ(VulkanExactSearch(context(), VectorSet::of(none)).search(RowMatrixF::Ones(2, 8), 2).rows,
            (std::vector<int64_t>(4, -1)));
}

TEST_F(VulkanExactSearchTest, TooManyRowsForTheDeviceSayHowMany) {
  const RowMatrixF refs = RowMatrixF::Ones(2048, 256);  // 2 MiB
  ExactSearchShape shape = ExactSearchShape::forDevice(context().device());
  shape.max_rows_bytes = 1 << 20;
  try {
    VulkanExactSearch(context(), VectorSet::of(refs), shape);
    ADD_FAILURE() << "2 MiB of rows accepted within a 1 MiB budget";
  } catch (const DeviceLimitError& e) {
    EXPECT_NE(std::string(e.what()).find("2048 non-zero rows of 256 floats need 2 MiB"), std::string::npos)
        << e.what();
  }
}

// ---------------------------------------------------------------------------------------
// LSH

TEST(LshParams, CheckNamesTheBadField) {
  LshParams p;
  EXPECT_NO_THROW(p.check());
  p.tables = 0;
  EXPECT_THROW(p.check(), std::invalid_argument);
  p = {};
  p.bits = 31;
  EXPECT_THROW(p.check(), std::invalid_argument);
  p = {};
  p.probes = 31;
  EXPECT_THROW(p.check(), std::invalid_argument);
  p.probes = -1;
  EXPECT_THROW(p.check(), std::invalid_argument);
  p.bits = 4;
  p.probes = 10;  // more than bits: every bit is probed
  EXPECT_NO_THROW(p.check());
}

TEST(LshIndex, RecallAgainstExactSearchOnClusteredVectors) {
  const Clustered c = clustered(2000, 256, 200, 31, 100);
  const SearchResult exact = CpuExactSearch(VectorSet::of(c.refs)).search(c.queries, 10);
  LshIndex index(VectorSet::of(c.refs));
  const auto [plain1, plain10] = recall(index.search(c.queries, 10, 0), exact);
  const double plain_candidates = index.lastStats().candidates;
  const SearchResult multi = index.search(c.queries, 10);
  const auto [multi1, multi10] = recall(multi, exact);
  // Multi-probe must reach what plain hashing misses at 10 (the bounds leave room below what it
  // reaches).
  EXPECT_GE(plain1, 0.97);
  EXPECT_GE(plain10, 0.60);
  EXPECT_GE(multi1, 0.97);
  EXPECT_GE(multi10, 0.95);
  EXPECT_LT(index.lastStats().candidates, 200);  // a fraction of the 2000 rows
  EXPECT_GT(index.lastStats().candidates, plain_candidates);
  // Rows found are ranked exactly as the exact search ranks them, to the bit.
  for (size_t q = 0; q < exact.queries(); ++q)
    for (int j = 0; j < 10; ++j)
      if (multi.row(q, j) == exact.row(q, j)) {
        EXPECT_EQ(multi.distance(q, j), exact.distance(q, j));
      }
}

TEST(LshIndex, HashesArePortableAndFollowTheSeed) {
  // The hash functions are not stored, only their seed: a change to the generator or the
  // rotation would silently break every saved index. These values pin them.
  RowMatrixF refs(1, 100);
  for (int d = 0; d < 100; ++d) refs(0, d) = std::sin(0.7f * float(d + 1));
  LshParams p;
  p.tables = 4;
  p.bits = 16;
  p.center = false;
  const std::vector<uint32_t> h = LshIndex(VectorSet::of(refs), p).hashes(refs.data());
  EXPECT_EQ(h, (std::vector<uint32_t>{10793, 1287, 17897, 12293}));
  p.seed += 1;
  EXPECT_NE(LshIndex(VectorSet::of(refs), p).hashes(refs.data()), h);
}

TEST(LshIndex, SerialiseThenBorrowGivesIdenticalResults) {
  const Clustered c = clustered(1200, 64, 50, 41, 30);
  LshIndex built(VectorSet::of(c.refs));
  const std::vector<uint8_t> bytes = built.serialize();
  AlignedBytes mapped(bytes);
  LshIndex borrowed = LshIndex::borrow(mapped.span(), VectorSet::of(c.refs));
  EXPECT_TRUE(borrowed.borrowed());
  EXPECT_FALSE(built.borrowed());
  EXPECT_EQ(borrowed.hashedRows(), built.hashedRows());
  EXPECT_EQ(borrowed.params().bits, built.params().bits);
  EXPECT_EQ(borrowed.params().probes, built.params().probes);
  for (int probes : {0, 3})
    expectIdentical(borrowed.search(c.queries, 10, probes), built.search(c.queries, 10, probes));
  EXPECT_EQ(borrowed.serialize(), bytes);
  // Borrowing copies nothing: the tables are the mapped bytes themselves.
  EXPECT_EQ(borrowed.center().data(), reinterpret_cast<const float*>(mapped.span().data() + 56));
}

TEST(LshIndex, ConstSearchRunsOnSeveralThreadsAtOnce) {
  const Clustered c = clustered(1000, 64, 40, 45, 0);
  const LshIndex index(VectorSet::of(c.refs));
  LshIndex::Stats stats;
  const SearchResult want = index.search(c.queries, 10, 5, &stats);
  EXPECT_GT(stats.candidates, 0);
  EXPECT_EQ(stats.buckets, 32 * 6);
  std::vector<SearchResult> got(4);
  std::vector<std::thread> threads;
  for (auto& g : got) threads.emplace_back([&] { g = index.search(c.queries, 10, 5, nullptr); });
  for (auto& t : threads) t.join();
  for (const auto& g : got) expectIdentical(g, want);
}

TEST(LshIndex, MalformedBytesAreRefusedWithTheReason) {
  const Clustered c = clustered(300, 32, 1, 43, 0);
  LshParams p;
  p.tables = 4;
  const std::vector<uint8_t> good = LshIndex(VectorSet::of(c.refs), p).serialize();
  const VectorSet v = VectorSet::of(c.refs);
  const size_t tables_at = 56 + 32 * 4, ids_at = tables_at + 4 * 300 * 4;
  auto refused = [&](std::vector<uint8_t> bytes, const char* reason, VectorSet vectors) {
    AlignedBytes b(bytes);
    try {
      LshIndex::borrow(b.span(), vectors);
      ADD_FAILURE() << "accepted bytes that should fail with: " << reason;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(reason), std::string::npos) << e.what();
    }
  };
  refused(std::vector<uint8_t>(good.begin(), good.begin() + 20), "header", v);
  refused(std::vector<uint8_t>(good.begin(), good.end() - 8), "expected", v);
  auto bad = good;
  bad[0] = 'X';
  refused(bad, "magic", v);
  bad = good;
  bad[8] = 9;
  refused(bad, "version", v);
  bad = good;
  bad[16 + 4] = 0;  // bits
  refused(bad, "bits", v);
  bad = good;
  std::memset(bad.data() + tables_at, 0xFF, 4);  // a hash of 32 bits
  refused(bad, "hash", v);
  bad = good;
  std::memset(bad.data() + ids_at, 0x7F, 4);  // a row beyond the set
  refused(bad, "row", v);
  bad = good;
  std::swap_ranges(bad.begin() + ptrdiff_t(tables_at), bad.begin() + ptrdiff_t(tables_at) + 4,
                   bad.begin() + ptrdiff_t(tables_at) + 4 * 299);  // first and last hashes
  refused(bad, "sorted", v);
  refused(good, "dims", {c.refs.data(), 300, 31});
  refused(good, "rows", {c.refs.data(), 299, 32});
  // Misaligned: the same bytes one past an 8-byte boundary.
  AlignedBytes shifted(std::vector<uint8_t>(good.size() + 1));
  std::memcpy(shifted.data() + 1, good.data(), good.size());
  EXPECT_THROW(LshIndex::borrow({shifted.data() + 1, good.size()}, v), std::runtime_error);
}

TEST(LshIndex, AppendAndRemoveEqualARebuild) {
  const Clustered c = clustered(1500, 64, 60, 47, 25);
  LshParams p;
  p.tables = 16;
  const RowMatrixF first = c.refs.topRows(1000);
  LshIndex index(VectorSet::of(first), p);
  const std::vector<float> center(index.center().begin(), index.center().end());
  // Append to a borrowed index: it copies its arrays first.
  AlignedBytes mapped(index.serialize());
  LshIndex updated = LshIndex::borrow(mapped.span(), VectorSet::of(first));
  updated.append(VectorSet::of(c.refs));
  EXPECT_FALSE(updated.borrowed());
  LshIndex rebuilt(VectorSet::of(c.refs), p, center);
  EXPECT_EQ(updated.serialize(), rebuilt.serialize());
  expectIdentical(updated.search(c.queries, 10), rebuilt.search(c.queries, 10));

  // Remove rows, among them zero rows and the last one, given in any order.
  const std::vector<int64_t> removed = {1499, 3, 24, 700, 1000, 49, 2};
  std::vector<int64_t> keep;
  for (int64_t r = 0; r < 1500; ++r)
    if (std::find(removed.begin(), removed.end(), r) == removed.end()) keep.push_back(r);
  RowMatrixF kept(Eigen::Index(keep.size()), 64);
  for (size_t i = 0; i < keep.size(); ++i) kept.row(Eigen::Index(i)) = c.refs.row(keep[i]);
  updated.removeRows(removed, VectorSet::of(kept));
  LshIndex rebuilt_kept(VectorSet::of(kept), p, center);
  EXPECT_EQ(updated.rows(), 1493);
  EXPECT_EQ(updated.serialize(), rebuilt_kept.serialize());
  expectIdentical(updated.search(c.queries, 10), rebuilt_kept.search(c.queries, 10));

  EXPECT_THROW(updated.removeRows(std::vector<int64_t>{5, 5}, {kept.data(), 1491, 64}),
               std::invalid_argument);
  EXPECT_THROW(updated.removeRows(std::vector<int64_t>{1493}, {kept.data(), 1492, 64}),
               std::invalid_argument);
  EXPECT_THROW(updated.append({kept.data(), 10, 64}), std::invalid_argument);
}

TEST(LshIndex, ZeroRowsAreNeverReturnedAndMissingRowsAreMinusOne) {
  const Clustered c = clustered(400, 32, 20, 53, 4);  // a quarter of the rows are zero
  LshParams p;
  p.bits = 4;  // large buckets: every query sees most rows
  p.probes = 4;
  LshIndex index(VectorSet::of(c.refs), p);
  EXPECT_EQ(index.hashedRows(), 300);
  RowMatrixF queries(21, 32);
  queries.topRows(20) = c.queries;
  queries.row(20).setZero();  // nearer every zero row than any other
  const SearchResult r = index.search(queries, 400);
  for (size_t q = 0; q < r.queries(); ++q)
    for (int j = 0; j < r.k; ++j) {
      const int64_t row = r.row(q, j);
      if (row < 0) {
        EXPECT_EQ(r.distance(q, j), kInf);
        continue;
      }
      EXPECT_GT(c.refs.row(row).squaredNorm(), 0) << "query " << q << " got zero row " << row;
    }
  // 300 non-zero rows at most: the rest of the 400 are -1.
  for (size_t q = 0; q < r.queries(); ++q) EXPECT_EQ(r.row(q, 300), -1);
  EXPECT_THROW(index.search(queries, 0), std::invalid_argument);
  EXPECT_THROW(index.search(queries, 1, 31), std::invalid_argument);
  expectIdentical(index.search(queries, 5, 30), index.search(queries, 5, 4));  // at most bits probes
}

TEST(LshIndex, EmptyAndAllZeroSets) {
  RowMatrixF zeros = RowMatrixF::Zero(5, 16);
  LshIndex index(VectorSet::of(zeros));
  EXPECT_EQ(index.hashedRows(), 0);
  EXPECT_TRUE(index.center().empty());
  EXPECT_EQ(index.search(RowMatrixF::Ones(2, 16), 3).rows, (std::vector<int64_t>(6, -1)));
  AlignedBytes bytes(index.serialize());
  EXPECT_EQ(LshIndex::borrow(bytes.span(), VectorSet::of(zeros)).search(RowMatrixF::Ones(1, 16), 1).rows,
            (std::vector<int64_t>{-1}));
}

}  // namespace
}  // namespace jaguar
