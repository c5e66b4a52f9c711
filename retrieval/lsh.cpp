#include "retrieval/lsh.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <exception>
#include <functional>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "pipeline/parallel.hpp"
#include "retrieval/random_rotation.hpp"

namespace jaguar {

namespace {

// The byte format reads and writes integers and floats as they lie in memory.
static_assert(std::endian::native == std::endian::little);

constexpr char kMagic[8] = {'J', 'A', 'G', 'U', 'A', 'R', 'L', 'H'};
constexpr uint32_t kFormatVersion = 1;
constexpr uint32_t kFlagCentered = 1;
constexpr int kMaxBits = 30;

// The fixed-size head of the byte format; the arrays follow at 8-byte-aligned offsets:
// centre (dims floats, when centred), keys (tables x entries uint32), rows (the same).
struct Header {
  char magic[8];
  uint32_t version;
  uint32_t dims;
  uint32_t tables;
  uint32_t bits;
  uint32_t probes;
  uint32_t flags;
  uint64_t seed;
  uint64_t rows;     // of the vector set, zero rows included
  uint64_t entries;  // pairs per table: the non-zero rows
};
static_assert(sizeof(Header) == 56);

uint64_t align8(uint64_t bytes) { return (bytes + 7) / 8 * 8; }

// Squared norm in double; throws when the row is not finite.
double checkedSquaredNorm(const float* x, int dims, int64_t row) {
  double s = 0;
  for (int c = 0; c < dims; ++c) s += double(x[c]) * x[c];
  if (!std::isfinite(s))
    throw std::invalid_argument("LshIndex: row " + std::to_string(row) +
                                " is not finite (NaN, infinite or too large to square)");
  return s;
}

// Sorts a table's (key, row) pairs by key then row and splits them into the two arrays.
void sortTable(std::vector<uint64_t>& pairs, uint32_t* keys, uint32_t* ids) {
  std::sort(pairs.begin(), pairs.end());
  for (size_t i = 0; i < pairs.size(); ++i) {
    keys[i] = uint32_t(pairs[i] >> 32);
    ids[i] = uint32_t(pairs[i]);
  }
}

// The mean of the rows with a non-zero norm (empty when there are none).
std::vector<float> meanOfNonzeroRows(const VectorSet& vectors) {
  vectors.check("LshIndex");
  std::vector<double> sum(size_t(vectors.dims), 0.0);
  int64_t count = 0;
  for (int64_t r = 0; r < vectors.rows; ++r) {
    const float* x = vectors.row(r);
    if (checkedSquaredNorm(x, vectors.dims, r) == 0) continue;
    for (int c = 0; c < vectors.dims; ++c) sum[size_t(c)] += x[c];
    ++count;
  }
  std::vector<float> mean;
  if (count > 0)
    for (double v : sum) mean.push_back(float(v / double(count)));
  return mean;
}

[[noreturn]] void malformed(const std::string& what) {
  throw std::runtime_error("LshIndex::borrow: malformed index bytes: " + what);
}

}  // namespace

void LshParams::check() const {
  if (tables < 1 || tables > 1024)
    throw std::invalid_argument("LshParams::tables must lie in [1, 1024] (paper: 32)");
  if (bits < 1 || bits > kMaxBits)
    throw std::invalid_argument("LshParams::bits must lie in [1, " + std::to_string(kMaxBits) + "]");
  if (probes < 0 || probes > kMaxBits)
    throw std::invalid_argument("LshParams::probes must lie in [0, " + std::to_string(kMaxBits) +
                                "] (0 = no multi-probe), got " + std::to_string(probes));
}

// ---------------------------------------------------------------------------------------
// Construction

void LshIndex::init(VectorSet vectors, const LshParams& params) {
  params.check();
  vectors.check("LshIndex");
  if (vectors.rows >= int64_t(std::numeric_limits<uint32_t>::max()))
    throw std::invalid_argument("LshIndex: rows are stored as uint32: at most 2^32 - 2 rows");
  params_ = params;
  vectors_ = vectors;
  // The rotation: enough blocks for tables x bits coordinates, drawn without repeats.
  Rotation& r = rotation_;
  r.padded = int(std::bit_ceil(uint32_t(std::max(vectors.dims, 2))));
  const int64_t needed = int64_t(params.tables) * params.bits;
  r.blocks = int((needed + r.padded - 1) / r.padded);
  SplitMix64 rng(params.seed);
  r.signs.resize(size_t(r.blocks) * 2 * size_t(r.padded));
  for (size_t i = 0; i < r.signs.size(); i += 64) {
    const uint64_t word = rng.next();
    for (size_t b = 0; b < 64 && i + b < r.signs.size(); ++b) r.signs[i + b] = (word >> b & 1) ? -1.0f : 1.0f;
  }
  // A partial Fisher-Yates shuffle of the blocks x padded coordinates.
  std::vector<uint32_t> all(size_t(r.blocks) * size_t(r.padded));
  for (size_t i = 0; i < all.size(); ++i) all[i] = uint32_t(i);
  for (size_t i = 0; i < size_t(needed); ++i) std::swap(all[i], all[i + size_t(rng.below(all.size() - i))]);
  r.coords.assign(all.begin(), all.begin() + needed);
}

LshIndex::LshIndex(VectorSet vectors, const LshParams& params)
    : LshIndex(vectors, params, params.center ? meanOfNonzeroRows(vectors) : std::vector<float>()) {}

LshIndex::LshIndex(VectorSet vectors, const LshParams& params, std::span<const float> center) {
  init(vectors, params);
  if (!center.empty()) {
    if (center.size() != size_t(vectors.dims))
      throw std::invalid_argument("LshIndex: the centre has " + std::to_string(center.size()) +
                                  " dims, the rows " + std::to_string(vectors.dims));
    for (float c : center)
      if (!std::isfinite(c)) throw std::invalid_argument("LshIndex: the centre is not finite");
    owned_center_.assign(center.begin(), center.end());
  }
  params_.center = !owned_center_.empty();
  center_ = owned_center_;
  std::vector<uint32_t> codes, rows;
  hashRows(0, codes, rows);
  entries_ = int64_t(rows.size());
  const size_t m = rows.size(), tables = size_t(params_.tables);
  owned_keys_.resize(tables * m);
  owned_ids_.resize(tables * m);
  parallelFor(int64_t(tables), [&](int64_t t0, int64_t t1) {
    std::vector<uint64_t> pairs(m);
    for (int64_t t = t0; t < t1; ++t) {
      for (size_t i = 0; i < m; ++i) pairs[i] = uint64_t(codes[i * tables + size_t(t)]) << 32 | rows[i];
      sortTable(pairs, owned_keys_.data() + size_t(t) * m, owned_ids_.data() + size_t(t) * m);
    }
  });
  keys_ = owned_keys_;
  ids_ = owned_ids_;
}

void LshIndex::project(const float* x, float* y) const {
  const Rotation& r = rotation_;
  const int dims = vectors_.dims, p = r.padded;
  for (int b = 0; b < r.blocks; ++b) {
    float* out = y + size_t(b) * size_t(p);
    const float* s1 = r.signs.data() + size_t(b) * 2 * size_t(p);
    const float* s2 = s1 + p;
    if (center_.empty())
      for (int c = 0; c < dims; ++c) out[c] = x[c] * s1[c];
    else
      for (int c = 0; c < dims; ++c) out[c] = (x[c] - center_[size_t(c)]) * s1[c];
    std::fill(out + dims, out + p, 0.0f);
    walshHadamard(out, p);
    for (int c = 0; c < p; ++c) out[c] *= s2[c];
    walshHadamard(out, p);
  }
}

std::vector<uint32_t> LshIndex::hashes(const float* vector) const {
  std::vector<float> y(size_t(rotation_.blocks) * size_t(rotation_.padded));
  project(vector, y.data());
  std::vector<uint32_t> out(size_t(params_.tables), 0);
  const int bits = params_.bits;
  for (int t = 0; t < params_.tables; ++t)
    for (int b = 0; b < bits; ++b)
      out[size_t(t)] |= uint32_t(y[rotation_.coords[size_t(t * bits + b)]] > 0) << b;
  return out;
}

void LshIndex::hashRows(int64_t first, std::vector<uint32_t>& codes, std::vector<uint32_t>& rows) const {
  rows.clear();
  for (int64_t r = first; r < vectors_.rows; ++r)
    if (checkedSquaredNorm(vectors_.row(r), vectors_.dims, r) > 0) rows.push_back(uint32_t(r));
  const size_t tables = size_t(params_.tables);
  codes.assign(rows.size() * tables, 0);
  parallelFor(int64_t(rows.size()), [&](int64_t i0, int64_t i1) {
    std::vector<float> y(size_t(rotation_.blocks) * size_t(rotation_.padded));
    const int bits = params_.bits;
    for (int64_t i = i0; i < i1; ++i) {
      project(vectors_.row(rows[size_t(i)]), y.data());
      for (size_t t = 0; t < tables; ++t) {
        uint32_t key = 0;
        for (int b = 0; b < bits; ++b)
          key |= uint32_t(y[rotation_.coords[t * size_t(bits) + size_t(b)]] > 0) << b;
        codes[size_t(i) * tables + t] = key;
      }
    }
  });
}

// ---------------------------------------------------------------------------------------
// Bytes

std::vector<uint8_t> LshIndex::serialize() const {
  Header h{};
  std::memcpy(h.magic, kMagic, sizeof(kMagic));
  h.version = kFormatVersion;
  h.dims = uint32_t(vectors_.dims);
  h.tables = uint32_t(params_.tables);
  h.bits = uint32_t(params_.bits);
  h.probes = uint32_t(params_.probes);
  h.flags = center_.empty() ? 0 : kFlagCentered;
  h.seed = params_.seed;
  h.rows = uint64_t(vectors_.rows);
  h.entries = uint64_t(entries_);
  const uint64_t center_bytes = align8(center_.size_bytes()), table_bytes = align8(keys_.size_bytes());
  std::vector<uint8_t> out(sizeof(Header) + center_bytes + 2 * table_bytes, 0);
  uint8_t* p = out.data();
  std::memcpy(p, &h, sizeof(h));
  p += sizeof(Header);
  if (!center_.empty()) std::memcpy(p, center_.data(), center_.size_bytes());
  p += center_bytes;
  if (!keys_.empty()) std::memcpy(p, keys_.data(), keys_.size_bytes());
  p += table_bytes;
  if (!ids_.empty()) std::memcpy(p, ids_.data(), ids_.size_bytes());
  return out;
}

LshIndex LshIndex::borrow(std::span<const uint8_t> bytes, VectorSet vectors) {
  if (bytes.size() < sizeof(Header))
    malformed(std::to_string(bytes.size()) + " bytes, fewer than the " + std::to_string(sizeof(Header)) +
              "-byte header");
  if (reinterpret_cast<uintptr_t>(bytes.data()) % 8 != 0)
    malformed("the bytes do not start at an 8-byte boundary");
  Header h;
  std::memcpy(&h, bytes.data(), sizeof(h));
  if (std::memcmp(h.magic, kMagic, sizeof(kMagic)) != 0) malformed("no LSH index magic (JAGUARLH)");
  if (h.version != kFormatVersion)
    malformed("format version " + std::to_string(h.version) + ", this build reads version " +
              std::to_string(kFormatVersion));
  if ((h.flags & ~kFlagCentered) != 0) malformed("unknown flags " + std::to_string(h.flags));
  LshParams params;
  params.tables = int(std::min<uint32_t>(h.tables, 1u << 20));
  params.bits = int(std::min<uint32_t>(h.bits, 1u << 20));
  params.probes = int(std::min<uint32_t>(h.probes, 1u << 20));
  params.seed = h.seed;
  params.center = (h.flags & kFlagCentered) != 0;
  try {
    params.check();
  } catch (const std::invalid_argument& e) {
    malformed(e.what());
  }
  try {
    vectors.check("LshIndex::borrow");
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(e.what());
  }
  if (h.dims != uint32_t(vectors.dims))
    malformed("built for " + std::to_string(h.dims) + " dims, the vectors have " +
              std::to_string(vectors.dims));
  if (h.rows != uint64_t(vectors.rows))
    malformed("built for " + std::to_string(h.rows) + " rows, the vectors have " +
              std::to_string(vectors.rows));
  if (h.entries > h.rows)
    malformed(std::to_string(h.entries) + " entries per table for " + std::to_string(h.rows) + " rows");
  const uint64_t center_bytes = params.center ? align8(uint64_t(h.dims) * 4) : 0;
  const uint64_t table_bytes = align8(h.entries * h.tables * 4);
  const uint64_t expected = sizeof(Header) + center_bytes + 2 * table_bytes;
  if (bytes.size() != expected)
    malformed(std::to_string(bytes.size()) + " bytes, expected " + std::to_string(expected) + " for " +
              std::to_string(h.tables) + " tables of " + std::to_string(h.entries) + " entries" +
              (params.center ? " and a centre" : ""));

  LshIndex index;
  index.init(vectors, params);
  const uint8_t* p = bytes.data() + sizeof(Header);
  if (params.center) {
    index.center_ = {reinterpret_cast<const float*>(p), size_t(h.dims)};
    for (float c : index.center_)
      if (!std::isfinite(c)) malformed("the centre is not finite");
  }
  p += center_bytes;
  const size_t m = size_t(h.entries), total = m * size_t(h.tables);
  index.keys_ = {reinterpret_cast<const uint32_t*>(p), total};
  index.ids_ = {reinterpret_cast<const uint32_t*>(p + table_bytes), total};
  index.entries_ = int64_t(m);
  index.borrowed_ = true;
  // Everything search relies on: hashes in range, rows in range, each table sorted by (key, row).
  const uint64_t key_limit = uint64_t(1) << params.bits;
  for (size_t t = 0; t < size_t(h.tables); ++t) {
    const uint32_t* keys = index.keys_.data() + t * m;
    const uint32_t* ids = index.ids_.data() + t * m;
    for (size_t i = 0; i < m; ++i) {
      if (keys[i] >= key_limit)
        malformed("table " + std::to_string(t) + " has hash " + std::to_string(keys[i]) + " of more than " +
                  std::to_string(params.bits) + " bits");
      if (ids[i] >= h.rows)
        malformed("table " + std::to_string(t) + " has row " + std::to_string(ids[i]) + " of " +
                  std::to_string(h.rows));
      if (i > 0 && (keys[i] < keys[i - 1] || (keys[i] == keys[i - 1] && ids[i] <= ids[i - 1])))
        malformed("table " + std::to_string(t) + " is not sorted by (hash, row) at entry " +
                  std::to_string(i));
    }
  }
  return index;
}

void LshIndex::own() {
  if (!borrowed_) return;
  owned_center_.assign(center_.begin(), center_.end());
  owned_keys_.assign(keys_.begin(), keys_.end());
  owned_ids_.assign(ids_.begin(), ids_.end());
  center_ = owned_center_;
  keys_ = owned_keys_;
  ids_ = owned_ids_;
  borrowed_ = false;
}

// ---------------------------------------------------------------------------------------
// Updates

void LshIndex::append(VectorSet vectors) {
  vectors.check("LshIndex::append");
  if (vectors.dims != vectors_.dims)
    throw std::invalid_argument("LshIndex::append: the vectors have " + std::to_string(vectors.dims) +
                                " dims, the index " + std::to_string(vectors_.dims));
  if (vectors.rows < vectors_.rows)
    throw std::invalid_argument("LshIndex::append: the new set has " + std::to_string(vectors.rows) +
                                " rows, fewer than the " + std::to_string(vectors_.rows) + " indexed");
  if (vectors.rows >= int64_t(std::numeric_limits<uint32_t>::max()))
    throw std::invalid_argument("LshIndex::append: at most 2^32 - 2 rows");
  own();
  const int64_t first = vectors_.rows;
  const VectorSet old = vectors_;
  vectors_ = vectors;
  std::vector<uint32_t> codes, rows;
  try {
    hashRows(first, codes, rows);
  } catch (...) {
    vectors_ = old;
    throw;
  }
  const size_t m = size_t(entries_), added = rows.size(), tables = size_t(params_.tables), total = m + added;
  std::vector<uint32_t> keys(tables * total), ids(tables * total);
  parallelFor(int64_t(tables), [&](int64_t t0, int64_t t1) {
    std::vector<uint64_t> fresh(added);
    for (int64_t t = t0; t < t1; ++t) {
      for (size_t i = 0; i < added; ++i) fresh[i] = uint64_t(codes[i * tables + size_t(t)]) << 32 | rows[i];
      std::sort(fresh.begin(), fresh.end());
      // Merge by (key, row): the old pairs are sorted so, and every new row is above the old.
      const uint32_t* ok = keys_.data() + size_t(t) * m;
      const uint32_t* oi = ids_.data() + size_t(t) * m;
      uint32_t* nk = keys.data() + size_t(t) * total;
      uint32_t* ni = ids.data() + size_t(t) * total;
      size_t a = 0, b = 0, o = 0;
      while (a < m || b < added) {
        const bool take_old = b == added || (a < m && ok[a] <= uint32_t(fresh[b] >> 32));
        if (take_old) {
          nk[o] = ok[a];
          ni[o++] = oi[a++];
        } else {
          nk[o] = uint32_t(fresh[b] >> 32);
          ni[o++] = uint32_t(fresh[b++]);
        }
      }
    }
  });
  owned_keys_ = std::move(keys);
  owned_ids_ = std::move(ids);
  keys_ = owned_keys_;
  ids_ = owned_ids_;
  entries_ = int64_t(total);
}

void LshIndex::removeRows(std::span<const int64_t> removed, VectorSet vectors) {
  vectors.check("LshIndex::removeRows");
  const int64_t n = vectors_.rows;
  std::vector<int64_t> renumber(size_t(n), 0);
  for (int64_t r : removed) {
    if (r < 0 || r >= n)
      throw std::invalid_argument("LshIndex::removeRows: row " + std::to_string(r) + " is not one of the " +
                                  std::to_string(n) + " rows");
    if (renumber[size_t(r)] < 0)
      throw std::invalid_argument("LshIndex::removeRows: row " + std::to_string(r) + " is given twice");
    renumber[size_t(r)] = -1;
  }
  if (vectors.dims != vectors_.dims || vectors.rows != n - int64_t(removed.size()))
    throw std::invalid_argument(
        "LshIndex::removeRows: the new set must have the " + std::to_string(vectors_.dims) + " dims and " +
        std::to_string(n - int64_t(removed.size())) +
        " rows of the old one without the removed rows; it has " + std::to_string(vectors.dims) +
        " dims and " + std::to_string(vectors.rows) + " rows");
  int64_t next = 0;
  for (int64_t& r : renumber) r = r < 0 ? -1 : next++;
  own();
  // Renumbering keeps the order of rows, so every table stays sorted by (key, row).
  const size_t m = size_t(entries_), tables = size_t(params_.tables);
  size_t kept = 0;
  for (size_t i = 0; i < m; ++i) kept += renumber[ids_[i]] >= 0;  // table 0 holds every hashed row once
  std::vector<uint32_t> keys(tables * kept), ids(tables * kept);
  for (size_t t = 0; t < tables; ++t) {
    size_t o = t * kept;
    for (size_t i = t * m; i < (t + 1) * m; ++i)
      if (const int64_t r = renumber[ids_[i]]; r >= 0) {
        keys[o] = keys_[i];
        ids[o++] = uint32_t(r);
      }
    if (o != (t + 1) * kept) throw std::logic_error("LshIndex::removeRows: tables hold different rows");
  }
  owned_keys_ = std::move(keys);
  owned_ids_ = std::move(ids);
  keys_ = owned_keys_;
  ids_ = owned_ids_;
  entries_ = int64_t(kept);
  vectors_ = vectors;
}

// ---------------------------------------------------------------------------------------
// Search

std::string LshIndex::name() const {
  return "lsh (" + std::to_string(params_.tables) + " tables x " + std::to_string(params_.bits) + " bits" +
         (params_.probes > 0 ? ", " + std::to_string(std::min(params_.probes, params_.bits)) + " probes"
                             : "") +
         ")";
}

SearchResult LshIndex::search(const Eigen::Ref<const RowMatrixF>& queries, int k) {
  return search(queries, k, params_.probes);
}

SearchResult LshIndex::search(const Eigen::Ref<const RowMatrixF>& queries, int k, int probes) {
  stats_ = {};
  return search(queries, k, probes, &stats_);
}

SearchResult LshIndex::search(const Eigen::Ref<const RowMatrixF>& queries, int k, int probes,
                              Stats* stats) const {
  checkQueries(queries, vectors_.dims, k, "LshIndex");
  if (probes < 0 || probes > kMaxBits)
    throw std::invalid_argument("LshIndex: probes must lie in [0, " + std::to_string(kMaxBits) + "], got " +
                                std::to_string(probes));
  probes = std::min(probes, params_.bits);  // every bit flipped once at most
  const size_t n = size_t(queries.rows()), uk = size_t(k), tables = size_t(params_.tables);
  const int bits = params_.bits;
  SearchResult out;
  out.k = k;
  out.rows.assign(n * uk, -1);
  out.distances.assign(n * uk, std::numeric_limits<float>::infinity());
  if (stats) *stats = {};
  if (n == 0) return out;

  const size_t m = size_t(entries_);
  std::vector<float> y(size_t(rotation_.blocks) * size_t(rotation_.padded));
  std::vector<uint64_t> seen(size_t(vectors_.rows + 63) / 64, 0);
  std::vector<uint32_t> candidates;
  std::vector<std::pair<float, uint32_t>> ranked;
  std::vector<std::pair<float, uint32_t>> margins(static_cast<size_t>(bits));
  double total_candidates = 0;
  for (size_t q = 0; q < n; ++q) {
    const float* x = queries.row(Eigen::Index(q)).data();
    project(x, y.data());
    candidates.clear();
    for (size_t t = 0; t < tables; ++t) {
      const uint32_t* coords = rotation_.coords.data() + t * size_t(bits);
      uint32_t key = 0;
      for (int b = 0; b < bits; ++b) {
        const float v = y[coords[b]];
        key |= uint32_t(v > 0) << b;
        margins[size_t(b)] = {std::abs(v), uint32_t(b)};
      }
      if (probes > 0) std::partial_sort(margins.begin(), margins.begin() + probes, margins.end());
      const uint32_t* keys = keys_.data() + t * m;
      const uint32_t* ids = ids_.data() + t * m;
      for (int p = -1; p < probes; ++p) {
        const uint32_t probe = p < 0 ? key : key ^ (1u << margins[size_t(p)].second);
        const auto [lo, hi] = std::equal_range(keys, keys + m, probe);
        for (const uint32_t* i = ids + (lo - keys); i != ids + (hi - keys); ++i) {
          uint64_t& word = seen[*i / 64];
          const uint64_t bit = uint64_t(1) << (*i % 64);
          if (word & bit) continue;
          word |= bit;
          candidates.push_back(*i);
        }
      }
    }
    ranked.clear();
    for (size_t i = 0; i < candidates.size(); ++i) {
      // Rows are 21 KB (5248 floats), more than the hardware prefetcher runs ahead within a page:
      // fetching the next candidate's row while this one is summed saves a quarter of the time.
#if defined(__GNUC__)
      if (i + 1 < candidates.size()) {
        const char* next = reinterpret_cast<const char*>(vectors_.row(candidates[i + 1]));
        for (size_t b = 0; b < size_t(vectors_.dims) * sizeof(float); b += 64) __builtin_prefetch(next + b);
      }
#endif
      const uint32_t c = candidates[i];
      ranked.emplace_back(squaredDistance(x, vectors_.row(c), vectors_.dims), c);
      seen[c / 64] = 0;
    }
    const size_t keep = std::min(ranked.size(), uk);
    std::partial_sort(ranked.begin(), ranked.begin() + ptrdiff_t(keep), ranked.end());
    for (size_t j = 0; j < keep; ++j) {
      out.distances[q * uk + j] = ranked[j].first;
      out.rows[q * uk + j] = ranked[j].second;
    }
    total_candidates += double(candidates.size());
  }
  if (stats) *stats = {total_candidates / double(n), double(tables) * (1 + probes)};
  return out;
}

}  // namespace jaguar
