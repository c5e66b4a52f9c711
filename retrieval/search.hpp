// Nearest-neighbour search over the references' Fisher vectors, in the FAISS spirit: a tiny
// interface (search(queries, k) -> ids + distances), an exact search (device kernel and CPU)
// and the paper's LSH index with exact re-ranking (pipeline/lsh.hpp). Vectors are borrowed, not
// copied, so that an index memory-mapped from a file (index_builder/) is shared by every process
// that maps it.
//
// Zero rows: a reference without features has the all-zero Fisher vector (FisherEncoder), which
// is at distance 1 from every unit vector, nearer than most true matches. Every searcher skips
// rows whose squared norm is 0: they are never returned, and they count as absent when fewer
// than k rows remain.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "pipeline/encoding.hpp"
#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

/// A borrowed row-major matrix of reference vectors: row r is reference r (a row index, not an
/// id: the index file maps rows to ids). The memory must outlive every searcher built on it.
struct VectorSet {
  const float* data = nullptr;
  int64_t rows = 0;
  int dims = 0;
  const float* row(int64_t r) const { return data + r * dims; }

  /// A view of a row-major matrix (which must outlive the view).
  static VectorSet of(const RowMatrixF& m) { return {m.data(), m.rows(), static_cast<int>(m.cols())}; }
  /// Throws std::invalid_argument, naming `what`, when dims < 1, rows < 0, or data is null
  /// while rows > 0.
  void check(const char* what) const;
};

/// Results of n queries: entry (i, j) is the j-th nearest of query i, nearest first; rows are
/// row indices of the VectorSet, -1 (distance +inf) where fewer than k rows exist.
struct SearchResult {
  int k = 0;
  std::vector<int64_t> rows;     ///< n x k
  std::vector<float> distances;  ///< n x k, squared L2
  int64_t row(size_t query, int j) const { return rows[query * size_t(k) + size_t(j)]; }
  float distance(size_t query, int j) const { return distances[query * size_t(k) + size_t(j)]; }
  size_t queries() const { return k > 0 ? rows.size() / size_t(k) : 0; }
};

class VectorSearch {
 public:
  virtual ~VectorSearch() = default;
  /// The k nearest rows (squared L2) of each query row (n x dims). Ties: lower row first.
  /// Throws std::invalid_argument when k < 1, the dims differ or a query is not finite.
  virtual SearchResult search(const Eigen::Ref<const RowMatrixF>& queries, int k) = 0;
  virtual std::string name() const = 0;
};

/// The argument checks every searcher makes: throws std::invalid_argument, naming `what`, when
/// k < 1, the queries' dims differ from `dims` (unless there are none) or a query is not finite.
void checkQueries(const Eigen::Ref<const RowMatrixF>& queries, int dims, int k, const std::string& what);

/// Squared L2 distance of two float vectors, summed in float in a fixed order (16 partial sums,
/// whatever the alignment), so that every CPU searcher reports the same value for a pair:
/// CpuExactSearch and LshIndex agree bit for bit where they find the same rows. Relative error
/// below n * 2^-24 / 16 + 5 * 2^-24 (each partial sum adds n / 16 non-negative terms).
float squaredDistance(const float* a, const float* b, int n);

/// Brute force over every non-zero row, in two passes: an Eigen GEMM screens all rows by
/// |q|^2 + |r|^2 - 2 q.r (fast, but it cancels badly for near rows), then squaredDistance ranks
/// exactly every row that the screen's rounding-error bound cannot rule out (Higham's
/// gamma_n bound on a dot product of n terms, so nothing is lost to the cancellation). The
/// ranking is thus that of squaredDistance over all rows: nearest first, ties to the lower row.
/// One thread; the GEMM is blocked over queries and rows, so memory stays bounded. search()
/// writes no state: several threads may search at once.
class CpuExactSearch : public VectorSearch {
 public:
  /// Reads every row once (norms; zero rows found). Throws std::invalid_argument when a row is
  /// not finite.
  explicit CpuExactSearch(VectorSet vectors);
  SearchResult search(const Eigen::Ref<const RowMatrixF>& queries, int k) override;
  std::string name() const override { return "exact cpu (Eigen)"; }
  const VectorSet& vectors() const { return vectors_; }

 private:
  VectorSet vectors_;
  Eigen::VectorXf squared_norms_;      // per row, in float from double sums
  std::vector<int64_t> nonzero_rows_;  // rows with a non-zero norm, increasing
  double max_norm_ = 0;
};

/// Work shape of VulkanExactSearch, chosen per device (forDevice). Defaults: a GPU's.
struct ExactSearchShape {
  /// Invocations per workgroup of the distance kernel (shaders/search/distances.comp).
  uint32_t workgroup = 64;
  /// Reference rows per invocation of the distance kernel, kept in registers: each query value
  /// loaded serves this many.
  uint32_t rows_per_invocation = 2;
  /// Queries per workgroup of the distance kernel, the same for every invocation: each row
  /// value loaded serves this many. Calls with fewer queries use a one-query variant.
  uint32_t queries_per_invocation = 4;
  /// Invocations per workgroup of the top-k selection (shaders/search/select_topk.comp); each
  /// keeps its own sorted list in shared memory, so it is lowered to what shared memory holds.
  uint32_t select_workgroup = 32;
  /// The rows are cut into pieces for the selection (merged by a second pass) until about this
  /// many workgroups run, so that one query still occupies the device.
  uint32_t target_workgroups = 512;
  /// Pieces of fewer rows than this are not worth a split.
  uint32_t min_piece_rows = 1024;
  /// Largest storage-buffer range bound at once; 0 = the device's maxStorageBufferRange. The
  /// reference rows are stored in buffers of at most this size, and queries are cut into chunks
  /// whose distances fit it. Tests set it small to exercise the chunking.
  uint64_t max_binding_bytes = 0;
  /// Most device memory the rows may take; 0 = half the largest device-local heap (the rest is
  /// for the distances and results of a call, and for other stages).
  uint64_t max_rows_bytes = 0;

  static ExactSearchShape forDevice(const DeviceInfo& device);
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// Exact search on the device: shaders/search/distances.comp computes squared L2 distances
/// (sum of (q - r)^2 with fma, in float) of a chunk of queries to every row, select_topk.comp
/// keeps the k nearest of each piece of rows and merges the pieces; one submission per query
/// chunk. Results equal CpuExactSearch's but for the order of rows whose distances differ by
/// float rounding (relative 1e-6 or so); exact ties go to the lower row.
///
/// The non-zero rows are uploaded once, at construction, in buffers of at most
/// maxStorageBufferRange (128 MiB on lavapipe: 6393 rows of 5248 floats each); construction
/// throws DeviceLimitError, with the sizes, when they exceed ExactSearchShape::max_rows_bytes
/// (100 000 rows of 5248 floats are 2.1 GB; lavapipe has a 2 GiB heap). Not thread-safe.
class VulkanExactSearch : public VectorSearch {
 public:
  /// Largest k: the selection's sorted lists live in shared memory.
  static constexpr int kMaxK = 256;

  VulkanExactSearch(Context& context, VectorSet vectors);
  VulkanExactSearch(Context& context, VectorSet vectors, const ExactSearchShape& shape);
  /// Also throws std::invalid_argument when k > kMaxK.
  SearchResult search(const Eigen::Ref<const RowMatrixF>& queries, int k) override;
  std::string name() const override { return "exact vulkan (" + context_.device().name + ")"; }
  const ExactSearchShape& shape() const { return shape_; }
  /// Device times (ms) of the last search by stage.
  const std::vector<StageTime>& lastTimes() const { return times_; }

 private:
  struct Window {
    Buffer rows;  // rows [first, first + count) of the device's (non-zero) rows
    uint64_t first = 0, count = 0;
  };

  Context& context_;
  ExactSearchShape shape_;
  int dims_ = 0;
  uint32_t vec4_per_row_ = 0;    // dims rounded up to a multiple of 4, over 4
  uint64_t limit_ = 0;           // bytes bound at once
  std::vector<int64_t> rows_;    // device row -> VectorSet row (the non-zero rows)
  std::vector<Window> windows_;  // the rows, uploaded once
  std::shared_ptr<const Kernel> distances_one_, distances_many_;
  Sequence sequence_;
  Buffer queries_, distances_, partial_, result_;  // per call, grown on demand
  std::vector<StageTime> times_;
};

}  // namespace jaguar
