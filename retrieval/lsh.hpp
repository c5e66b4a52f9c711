// The paper's LSH index over the references' Fisher vectors: L hash tables of one B-bit hash
// function each; a query's candidates are the union of its buckets over all tables, re-ranked
// by exact distance. Tables are flat sorted arrays that serialise to bytes and load by
// borrowing a memory-mapped file's bytes; rows can be appended and removed without retraining.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "retrieval/search.hpp"

namespace jaguar {

/// Parameters of LshIndex. The defaults: multi-probe hyperplane LSH with the paper's 32 tables
/// (recall and speed against exact search and FLANN: docs/performance.md, "Search").
struct LshParams {
  /// Hash tables, one hash function each. 32: the paper's setting.
  int tables = 32;
  /// Bits of each table's hash (hyperplanes). More bits make buckets smaller (fewer candidates
  /// to re-rank: about rows / 2^bits unrelated ones per bucket) and near neighbours likelier to
  /// be missed; recall depends on bits, not on the row count, and the re-ranking cost grows with
  /// rows / 2^bits. 15 with 10 probes was the fastest setting of recall@10 >= 0.98 at 10 000
  /// rows (jaguar-bench search: 14 bits and 4 probes come close). At most 30.
  int bits = 15;
  /// Seed of the hash functions: they are generated from it (splitmix64), not stored, so an
  /// index file records only the seed. Indexes built with different seeds hash differently.
  uint64_t seed = 0x4A41475541520001ull;
  /// Multi-probe (Lv et al., VLDB 2007, restricted to Hamming distance 1): besides its own
  /// bucket, a query probes in every table the buckets that differ in one of the `probes` bits
  /// it is least sure of (the smallest |projection|, in that order). 0 = the paper's plain LSH;
  /// at most 30, and `bits` are probed when it is more. 10: see bits. search() may override it
  /// per call.
  int probes = 10;
  /// Hash x - mean rather than x. Fisher vectors share a large common component (every image
  /// has some of every visual word), so hyperplanes through the origin would split them
  /// unevenly: most buckets empty, a few huge. The mean of the non-zero rows at construction
  /// is stored with the index and kept through updates.
  bool center = true;

  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// Hyperplane LSH (Charikar's SimHash) with a shared, fast pseudo-random rotation: each bit is
/// the sign of one coordinate of H D2 H D1 (x - mean), where D1, D2 are random sign flips and H
/// the Walsh-Hadamard transform of the input zero-padded to a power of two (several such
/// rotations when tables x bits exceed it). The rotation costs 2 x 13 x 8192 additions for 5248
/// dims, about 30 us, instead of 32 x 14 x 5248 multiply-adds for as many Gaussian hyperplanes
/// (2.4 M, and 9 MB of them to read per query), and its hyperplanes are exactly orthogonal.
/// Hyperplane rather than cross-polytope LSH: cross-polytope hashes are finer for the same
/// number of tables but each needs its own rotation (32 rotations per query, over the 1 ms
/// budget), and hyperplane bits come with a natural margin, |projection|, which orders the
/// multi-probe sequence.
///
/// Tables: for each table, the (hash, row) pairs of the non-zero rows sorted by hash then row,
/// as two flat uint32 arrays; a bucket is an equal range of hashes. Zero rows are never
/// hashed, so never returned. Re-ranking uses squaredDistance (pipeline/search.hpp), so the
/// rows found are ranked exactly as CpuExactSearch ranks them, ties to the lower row.
///
/// Threads: the const search() may run on several threads at once while no update runs; the
/// other overloads record lastStats(), so one thread at a time.
class LshIndex : public VectorSearch {
 public:
  /// Hashes every non-zero row of `vectors` (on all cores). With params.center, the centre
  /// is the mean of the non-zero rows. Throws std::invalid_argument for bad parameters or a
  /// row that is not finite.
  explicit LshIndex(VectorSet vectors, const LshParams& params = {});
  /// With a given centre (dims floats; empty for none, whatever params.center says): a rebuild
  /// with an existing index's centre() hashes exactly as that index.
  LshIndex(VectorSet vectors, const LshParams& params, std::span<const float> center);

  LshIndex(LshIndex&&) noexcept = default;
  LshIndex& operator=(LshIndex&&) noexcept = default;
  LshIndex(const LshIndex&) = delete;
  LshIndex& operator=(const LshIndex&) = delete;

  /// A self-describing little-endian byte string: magic, format version, parameters, the
  /// centre and the tables, every array at an 8-byte-aligned offset. The vectors are not in
  /// it: the index file stores them as their own section.
  std::vector<uint8_t> serialize() const;
  /// An index over `vectors` whose centre and tables are views of `bytes` (serialize()'s
  /// output, e.g. a section of a memory-mapped index file), nothing copied: `bytes` must stay
  /// valid and unchanged while the index uses them (an update copies them first). Checks
  /// everything a search relies on (magic, version, sizes, parameters, dims and rows equal to
  /// vectors', hashes within range and sorted, rows within range, alignment) and throws
  /// std::runtime_error saying what is wrong otherwise.
  static LshIndex borrow(std::span<const uint8_t> bytes, VectorSet vectors);

  /// What a search did, per query on average.
  struct Stats {
    double candidates = 0;  ///< distinct rows re-ranked
    double buckets = 0;     ///< buckets probed (tables x (1 + probes))
  };

  /// search(queries, k, params().probes), recording lastStats().
  SearchResult search(const Eigen::Ref<const RowMatrixF>& queries, int k) override;
  /// With `probes` extra buckets per table (0 .. 30, at most `bits` used), recording lastStats().
  SearchResult search(const Eigen::Ref<const RowMatrixF>& queries, int k, int probes);
  /// The same, reporting to `stats` when not null: no state is written, so this one is safe on
  /// several threads at once.
  SearchResult search(const Eigen::Ref<const RowMatrixF>& queries, int k, int probes, Stats* stats) const;
  std::string name() const override;

  /// Adds rows at the end: `vectors` is the whole new set, whose first rows() rows are the
  /// indexed ones, unchanged (it may live elsewhere now). Only the new rows are hashed; the
  /// result equals an index built on `vectors` with this index's centre.
  void append(VectorSet vectors);
  /// Removes rows: `removed` are rows of the current set (any order, no repeats), `vectors` the
  /// new set, which is the current one without those rows, the others in order (row r becomes r
  /// minus the removed rows below it). The result equals an index built on `vectors` with this
  /// index's centre.
  void removeRows(std::span<const int64_t> removed, VectorSet vectors);

  const LshParams& params() const { return params_; }
  int64_t rows() const { return vectors_.rows; }
  int dims() const { return vectors_.dims; }
  /// The rows hashed into every table: the non-zero ones.
  int64_t hashedRows() const { return entries_; }
  /// The centre hashed around (dims floats), empty when none.
  std::span<const float> center() const { return center_; }
  /// Whether the tables are views of bytes given to borrow() (false after an update).
  bool borrowed() const { return borrowed_; }

  /// What the last non-const search did.
  const Stats& lastStats() const { return stats_; }

  /// The hash of every table of one vector (tables() values of bits() bits), for tests.
  std::vector<uint32_t> hashes(const float* vector) const;

 private:
  LshIndex() = default;
  void init(VectorSet vectors, const LshParams& params);
  // Hashes rows [first, vectors_.rows) that are non-zero: codes (row-major, tables per row) and
  // their rows.
  void hashRows(int64_t first, std::vector<uint32_t>& codes, std::vector<uint32_t>& rows) const;
  void own();  // copies borrowed arrays, before an update

  struct Rotation {
    int padded = 0;                // a power of two >= dims
    int blocks = 0;                // rotations: tables x bits coordinates over blocks x padded
    std::vector<float> signs;      // blocks x 2 x padded, +-1
    std::vector<uint32_t> coords;  // tables x bits coordinates of the blocks x padded outputs
  };
  // The blocks x padded projections of one vector; scratch: padded floats.
  void project(const float* x, float* y) const;

  LshParams params_;
  VectorSet vectors_;
  Rotation rotation_;
  int64_t entries_ = 0;  // hashed rows: entries per table
  // Views of owned_* or of borrowed bytes: table t's pairs are [t * entries_, (t + 1) * entries_).
  std::span<const float> center_;
  std::span<const uint32_t> keys_, ids_;
  std::vector<float> owned_center_;
  std::vector<uint32_t> owned_keys_, owned_ids_;
  bool borrowed_ = false;
  Stats stats_;
};

}  // namespace jaguar
