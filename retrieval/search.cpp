#include "retrieval/search.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <jaguar/shaders.hpp>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <thread>

#include "runtime/error.hpp"

namespace jaguar {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr uint32_t kNone = 0xFFFFFFFFu;  // NONE in the shaders
constexpr uint32_t kPoison = 0xDEADBEEFu;
constexpr double kUnit = 0x1.0p-24;  // unit roundoff of float

// Higham's gamma_n = n u / (1 - n u): the relative error bound of a sum of n terms in float,
// in any order.
double gamma(double n) { return n * kUnit / (1 - n * kUnit); }

std::string megabytes(uint64_t bytes) { return std::to_string((bytes + (1 << 19)) >> 20) + " MiB"; }

// Squared norm in double of every row: finite rows only.
std::vector<double> squaredNorms(const VectorSet& v, const char* what) {
  std::vector<double> out(size_t(v.rows));
  for (int64_t r = 0; r < v.rows; ++r) {
    const float* x = v.row(r);
    double s = 0;
    for (int c = 0; c < v.dims; ++c) s += double(x[c]) * x[c];
    if (!std::isfinite(s))
      throw std::invalid_argument(std::string(what) + ": reference row " + std::to_string(r) +
                                  " is not finite (NaN, infinite or too large to square)");
    out[size_t(r)] = s;
  }
  return out;
}

SearchResult emptyResult(size_t queries, int k) {
  SearchResult r;
  r.k = k;
  r.rows.assign(queries * size_t(k), -1);
  r.distances.assign(queries * size_t(k), kInf);
  return r;
}

}  // namespace

void checkQueries(const Eigen::Ref<const RowMatrixF>& queries, int dims, int k, const std::string& what) {
  if (k < 1) throw std::invalid_argument(what + ": k must be at least 1, got " + std::to_string(k));
  if (queries.rows() > 0 && queries.cols() != dims)
    throw std::invalid_argument(what + ": queries have " + std::to_string(queries.cols()) +
                                " dims, the references " + std::to_string(dims));
  for (Eigen::Index i = 0; i < queries.rows(); ++i)
    if (!queries.row(i).allFinite())
      throw std::invalid_argument(what + ": query " + std::to_string(i) + " is not finite");
}

void VectorSet::check(const char* what) const {
  if (dims < 1) throw std::invalid_argument(std::string(what) + ": vectors must have at least 1 dim");
  if (rows < 0) throw std::invalid_argument(std::string(what) + ": negative row count");
  if (rows > 0 && data == nullptr) throw std::invalid_argument(std::string(what) + ": null vector data");
}

float squaredDistance(const float* a, const float* b, int n) {
  // 16 partial sums in a fixed order: the compiler vectorises the inner loop, and the result
  // does not depend on the pointers' alignment (as Eigen's reductions would).
  constexpr int kLanes = 16;
  float acc[kLanes] = {};
  int i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (int l = 0; l < kLanes; ++l) {
      const float e = a[i + l] - b[i + l];
      acc[l] += e * e;
    }
  for (int l = 0; i < n; ++i, ++l) {
    const float e = a[i] - b[i];
    acc[l] += e * e;
  }
  for (int w = kLanes / 2; w > 0; w /= 2)
    for (int l = 0; l < w; ++l) acc[l] += acc[l + w];
  return acc[0];
}

// ---------------------------------------------------------------------------------------
// CpuExactSearch

CpuExactSearch::CpuExactSearch(VectorSet vectors) : vectors_(vectors) {
  vectors_.check("CpuExactSearch");
  const std::vector<double> norms = squaredNorms(vectors_, "CpuExactSearch");
  squared_norms_.resize(Eigen::Index(vectors_.rows));
  double max_norm = 0;
  for (int64_t r = 0; r < vectors_.rows; ++r) {
    squared_norms_[Eigen::Index(r)] = float(norms[size_t(r)]);
    if (norms[size_t(r)] > 0) nonzero_rows_.push_back(r);
    max_norm = std::max(max_norm, norms[size_t(r)]);
  }
  max_norm_ = std::sqrt(max_norm);
}

SearchResult CpuExactSearch::search(const Eigen::Ref<const RowMatrixF>& queries, int k) {
  checkQueries(queries, vectors_.dims, k, "CpuExactSearch");
  const size_t n = size_t(queries.rows());
  SearchResult out = emptyResult(n, k);
  const int64_t rows = vectors_.rows;
  if (n == 0 || nonzero_rows_.empty()) return out;
  const int dims = vectors_.dims;
  // The error bound of a dot product and of squaredDistance (3 roundings a term, 4 + 3 to add
  // the partial sums): within gamma(dims + 8).
  const double g = gamma(dims + 8);
  // Blocks: the screen of a query block over all rows is at most 2^24 floats (64 MiB); the
  // GEMM takes rows in blocks that stay in cache.
  const int64_t query_block = std::clamp<int64_t>((int64_t(1) << 24) / std::max<int64_t>(rows, 1), 1, 64);
  constexpr int64_t kRowBlock = 2048;
  const Eigen::Map<const RowMatrixF> all(vectors_.data, Eigen::Index(rows), dims);
  RowMatrixF screen;
  std::vector<float> valid;
  std::vector<std::pair<float, int64_t>> ranked;

  for (size_t q0 = 0; q0 < n; q0 += size_t(query_block)) {
    const Eigen::Index qn = Eigen::Index(std::min(n - q0, size_t(query_block)));
    const auto block = queries.middleRows(Eigen::Index(q0), qn);
    screen.resize(qn, Eigen::Index(rows));
    for (int64_t r0 = 0; r0 < rows; r0 += kRowBlock) {
      const Eigen::Index rn = Eigen::Index(std::min(kRowBlock, rows - r0));
      screen.middleCols(Eigen::Index(r0), rn).noalias() =
          block * all.middleRows(Eigen::Index(r0), rn).transpose();
    }
    for (Eigen::Index i = 0; i < qn; ++i) {
      const float* q = queries.row(Eigen::Index(q0) + i).data();
      double qq = 0;
      for (int c = 0; c < dims; ++c) qq += double(q[c]) * q[c];
      const float qn2 = float(qq);
      auto s = screen.row(i);
      s = (s.array() * -2.0f + squared_norms_.transpose().array()) + qn2;
      // The k-th smallest screen value among the non-zero rows.
      valid.clear();
      for (int64_t r : nonzero_rows_) valid.push_back(s[Eigen::Index(r)]);
      const size_t kk = std::min(valid.size(), size_t(k));
      std::nth_element(valid.begin(), valid.begin() + ptrdiff_t(kk - 1), valid.end());
      const double t = valid[kk - 1];
      // |screen - true| <= e: the dot product's bound g |q| |r| (times 2), plus the roundings
      // of the norms and of the two additions. squaredDistance is within g of the true
      // distance. k rows have screen <= t, so true <= t + e and squaredDistance <= (t + e)(1 + g):
      // the k-th smallest squaredDistance F is no more. A row with squaredDistance <= F has
      // true <= F / (1 - g), so screen <= t + 2e + 3g (t + e) (g < 1/3): every such row is
      // re-ranked.
      const double qnorm = std::sqrt(qq), m = max_norm_;
      const double e = 2 * g * qnorm * m + 4 * kUnit * (qnorm + m) * (qnorm + m);
      const double limit = t + 2 * e + 3 * g * (t + e) + 1e-30;
      ranked.clear();
      for (int64_t r : nonzero_rows_)
        if (double(s[Eigen::Index(r)]) <= limit)
          ranked.emplace_back(squaredDistance(q, vectors_.row(r), dims), r);
      const size_t keep = std::min(ranked.size(), size_t(k));
      std::partial_sort(ranked.begin(), ranked.begin() + ptrdiff_t(keep), ranked.end());
      const size_t o = (q0 + size_t(i)) * size_t(k);
      for (size_t j = 0; j < keep; ++j) {
        out.distances[o + j] = ranked[j].first;
        out.rows[o + j] = ranked[j].second;
      }
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------
// VulkanExactSearch

namespace {

// A (distance, index) pair of shaders/search/select_topk.comp (std430).
struct GpuPair {
  float d;
  uint32_t i;
};
static_assert(sizeof(GpuPair) == 8);

struct DistancePush {
  uint32_t query_count, row_count, vec4_per_row, dist_stride, dist_offset;
};
struct SelectPush {
  uint32_t k, count, stride, piece;
};

}  // namespace

ExactSearchShape ExactSearchShape::forDevice(const DeviceInfo& device) {
  ExactSearchShape s;
  if (device.isCpu()) {
    // Lavapipe loads per lane: workgroups of one subgroup, and 4 rows x 8 queries per invocation
    // so that each value loaded serves many distances (`jaguar-bench search`,
    // docs/performance.md). Larger tiles spill.
    s.workgroup = 8;
    s.rows_per_invocation = 4;
    s.queries_per_invocation = 8;
    s.select_workgroup = 8;
    s.target_workgroups = 4 * std::max(1u, std::thread::hardware_concurrency());
    s.min_piece_rows = 1024;
  }
  return s;
}

void ExactSearchShape::check() const {
  if (workgroup < 1 || workgroup > 1024)
    throw std::invalid_argument("ExactSearchShape::workgroup must lie in [1, 1024]");
  if (rows_per_invocation < 1 || rows_per_invocation > 16)
    throw std::invalid_argument("ExactSearchShape::rows_per_invocation must lie in [1, 16]");
  if (queries_per_invocation < 1 || queries_per_invocation > 16)
    throw std::invalid_argument("ExactSearchShape::queries_per_invocation must lie in [1, 16]");
  if (select_workgroup < 1 || select_workgroup > 1024)
    throw std::invalid_argument("ExactSearchShape::select_workgroup must lie in [1, 1024]");
  if (target_workgroups < 1)
    throw std::invalid_argument("ExactSearchShape::target_workgroups must be positive");
  if (min_piece_rows < 1) throw std::invalid_argument("ExactSearchShape::min_piece_rows must be positive");
  if (max_binding_bytes != 0 && max_binding_bytes < 4096)
    throw std::invalid_argument(
        "ExactSearchShape::max_binding_bytes must be 0 (the device's limit) or at least 4096");
}

VulkanExactSearch::VulkanExactSearch(Context& context, VectorSet vectors)
    : VulkanExactSearch(context, vectors, ExactSearchShape::forDevice(context.device())) {}

VulkanExactSearch::VulkanExactSearch(Context& context, VectorSet vectors, const ExactSearchShape& shape)
    : context_(context), shape_(shape), sequence_(context) {
  shape_.check();
  vectors.check("VulkanExactSearch");
  dims_ = vectors.dims;
  vec4_per_row_ = uint32_t(ceilDiv(uint64_t(dims_), 4));
  const std::vector<double> norms = squaredNorms(vectors, "VulkanExactSearch");
  for (int64_t r = 0; r < vectors.rows; ++r)
    if (norms[size_t(r)] > 0) rows_.push_back(r);
  if (rows_.size() >= kNone)
    throw std::invalid_argument("VulkanExactSearch: more than 2^32 - 2 non-zero rows");

  const DeviceInfo& dev = context.device();
  limit_ = std::min({shape_.max_binding_bytes ? shape_.max_binding_bytes : dev.max_storage_buffer_range,
                     dev.max_storage_buffer_range, dev.max_memory_allocation_size, dev.max_buffer_size});
  const uint64_t row_bytes = uint64_t(vec4_per_row_) * 16;
  const uint64_t m = rows_.size();
  if (row_bytes > limit_)
    throw DeviceLimitError("VulkanExactSearch: a row of " + std::to_string(dims_) + " floats (" +
                           std::to_string(row_bytes) + " bytes) exceeds the " + std::to_string(limit_) +
                           " bytes a binding may span on " + dev.name);
  const uint64_t total = m * row_bytes;
  const uint64_t budget = shape_.max_rows_bytes ? shape_.max_rows_bytes : dev.device_local_bytes / 2;
  if (budget > 0 && total > budget)
    throw DeviceLimitError("VulkanExactSearch: " + std::to_string(m) + " non-zero rows of " +
                           std::to_string(dims_) + " floats need " + megabytes(total) +
                           " of device memory, more than the " + megabytes(budget) + " allowed (" +
                           (shape_.max_rows_bytes
                                ? std::string("ExactSearchShape::max_rows_bytes")
                                : "half the " + megabytes(dev.device_local_bytes) + " heap of " + dev.name) +
                           "); search fewer rows at once, or use CpuExactSearch or LshIndex");

  // The rows in windows of at most limit_ bytes, each its own buffer (so nothing is bound at an
  // offset), few enough per window for the dispatch's x count.
  const uint64_t per_group = uint64_t(shape_.workgroup) * shape_.rows_per_invocation;
  const uint64_t window_rows =
      std::min(limit_ / row_bytes, uint64_t(dev.max_compute_workgroup_count[0]) * per_group);
  std::vector<float> staging;
  for (uint64_t first = 0; first < m; first += window_rows) {
    Window w;
    w.first = first;
    w.count = std::min(window_rows, m - first);
    w.rows = Buffer(context, w.count * row_bytes, MemoryUsage::Device, "search rows");
    // Straight from the set when the window's rows are contiguous there and need no padding.
    const bool contiguous =
        uint64_t(dims_) * 4 == row_bytes && rows_[first + w.count - 1] - rows_[first] == int64_t(w.count - 1);
    if (contiguous) {
      upload(context, w.rows, vectors.row(rows_[first]), w.count * row_bytes);
    } else {
      staging.assign(w.count * vec4_per_row_ * 4, 0.0f);
      for (uint64_t r = 0; r < w.count; ++r)
        std::copy_n(vectors.row(rows_[first + r]), dims_, staging.begin() + ptrdiff_t(r * vec4_per_row_ * 4));
      upload(context, w.rows, staging.data(), w.count * row_bytes);
    }
    windows_.push_back(std::move(w));
  }

  // The distances buffer is declared ReadWrite although the kernel only writes it: the
  // validation layer's synchronization checks count a writeonly storage buffer as read too.
  const std::vector<Access> access = {Access::Read, Access::Read, Access::ReadWrite};
  const std::array<uint32_t, 3> wg{shape_.workgroup, 1, 1};
  distances_one_ = context.kernel({"search_distances",
                                   shaders::search_distances,
                                   access,
                                   sizeof(DistancePush),
                                   wg,
                                   {1, shape_.rows_per_invocation}});
  distances_many_ = context.kernel({"search_distances",
                                    shaders::search_distances,
                                    access,
                                    sizeof(DistancePush),
                                    wg,
                                    {shape_.queries_per_invocation, shape_.rows_per_invocation}});
}

SearchResult VulkanExactSearch::search(const Eigen::Ref<const RowMatrixF>& queries, int k) {
  checkQueries(queries, dims_, k, "VulkanExactSearch");
  if (k > kMaxK)
    throw std::invalid_argument("VulkanExactSearch: k must be at most " + std::to_string(kMaxK) + ", got " +
                                std::to_string(k));
  const uint64_t n = uint64_t(queries.rows()), m = rows_.size();
  SearchResult out = emptyResult(n, k);
  times_.clear();
  if (n == 0 || m == 0) return out;
  const DeviceInfo& dev = context_.device();
  const uint64_t row_bytes = uint64_t(vec4_per_row_) * 16, uk = uint64_t(k);

  // --- plan ------------------------------------------------------------------------------
  // Selection lists: capacity k rounded up to a power of two (few pipeline variants), as many
  // invocations as shared memory holds lists.
  const uint32_t capacity = std::max(16u, std::bit_ceil(uint32_t(k)));
  uint32_t select_wg = shape_.select_workgroup;
  while (select_wg > 1 && uint64_t(select_wg) * (capacity * 8 + 8) > dev.max_compute_shared_memory_size)
    select_wg /= 2;
  if (uint64_t(select_wg) * (capacity * 8 + 8) > dev.max_compute_shared_memory_size)
    throw DeviceLimitError("VulkanExactSearch: a top-" + std::to_string(k) + " list needs more than the " +
                           std::to_string(dev.max_compute_shared_memory_size) +
                           " bytes of shared memory of " + dev.name);

  // Query chunks: their distances (chunk x m floats), queries and partial lists fit a binding,
  // and each chunk's queries start at a multiple of minStorageBufferOffsetAlignment (a power of
  // two, rows a multiple of 16 bytes).
  const uint64_t alignment = std::max<uint64_t>(1, dev.min_storage_buffer_offset_alignment);
  const uint64_t query_align = alignment / std::gcd(row_bytes, alignment);
  uint64_t chunk =
      std::min({n, limit_ / (m * 4), limit_ / row_bytes, uint64_t(dev.max_compute_workgroup_count[1])});
  uint64_t pieces =
      std::clamp<uint64_t>(ceilDiv(shape_.target_workgroups, chunk), 1, ceilDiv(m, shape_.min_piece_rows));
  chunk = std::min(chunk, limit_ / (pieces * uk * sizeof(GpuPair)));
  if (chunk < n) chunk = chunk / query_align * query_align;  // chunks start aligned
  if (chunk == 0)
    throw DeviceLimitError("VulkanExactSearch: the distances of " + std::to_string(query_align) +
                           " queries to " + std::to_string(m) + " rows exceed the " + std::to_string(limit_) +
                           " bytes a binding may span on " + dev.name + "; split the reference set");
  const uint64_t piece = ceilDiv(m, pieces);
  pieces = ceilDiv(m, piece);
  const uint64_t n_chunks = ceilDiv(n, chunk);
  const uint64_t result_chunk_bytes = ceilDiv(chunk * uk * sizeof(GpuPair), 256) * 256;

  const Kernel& distances = chunk >= shape_.queries_per_invocation ? *distances_many_ : *distances_one_;
  const uint32_t qpi = chunk >= shape_.queries_per_invocation ? shape_.queries_per_invocation : 1;
  const std::array<uint32_t, 3> swg{select_wg, 1, 1};
  const auto select = context_.kernel({"search_select_topk",
                                       shaders::search_select_topk,
                                       {Access::Read, Access::ReadWrite},
                                       sizeof(SelectPush),
                                       swg,
                                       {capacity, 0}});
  const auto merge = context_.kernel({"search_select_topk",
                                      shaders::search_select_topk,
                                      {Access::Read, Access::ReadWrite},
                                      sizeof(SelectPush),
                                      swg,
                                      {capacity, 1}});

  // --- buffers -----------------------------------------------------------------------------
  const uint64_t distance_bytes = chunk * m * 4, partial_bytes = chunk * pieces * uk * sizeof(GpuPair);
  ensureCapacity(context_, queries_, n * row_bytes, "search queries");
  ensureCapacity(context_, distances_, distance_bytes, "search distances");
  if (pieces > 1) ensureCapacity(context_, partial_, partial_bytes, "search partial top-k");
  ensureCapacity(context_, result_, n_chunks * result_chunk_bytes, "search results");
  if (uint32_t(dims_) == vec4_per_row_ * 4 && queries.outerStride() == dims_) {
    upload(context_, queries_, queries.data(), n * row_bytes);
  } else {
    RowMatrixF padded = RowMatrixF::Zero(Eigen::Index(n), Eigen::Index(vec4_per_row_ * 4));
    padded.leftCols(dims_) = queries;
    upload(context_, queries_, padded.data(), n * row_bytes);
  }

  // --- record ------------------------------------------------------------------------------
  sequence_.begin();
  // Poison: an entry no kernel writes decodes as an impossible pair and throws below.
  sequence_.fill(BufferRange(result_, 0, n_chunks * result_chunk_bytes), kPoison);
  sequence_.fill(BufferRange(distances_, 0, distance_bytes), kPoison);
  if (pieces > 1) sequence_.fill(BufferRange(partial_, 0, partial_bytes), kPoison);
  sequence_.timestamp("start");
  for (uint64_t c = 0; c < n_chunks; ++c) {
    const uint64_t q0 = c * chunk, qn = std::min(chunk, n - q0);
    const BufferRange chunk_queries(queries_, q0 * row_bytes, qn * row_bytes);
    const BufferRange dist(distances_, 0, qn * m * 4);
    const BufferRange results(result_, c * result_chunk_bytes, qn * uk * sizeof(GpuPair));
    for (const Window& w : windows_) {
      const DistancePush push{uint32_t(qn), uint32_t(w.count), vec4_per_row_, uint32_t(m), uint32_t(w.first)};
      sequence_.dispatch(distances, {chunk_queries, w.rows, dist},
                         {uint32_t(ceilDiv(w.count, uint64_t(shape_.workgroup) * shape_.rows_per_invocation)),
                          uint32_t(ceilDiv(qn, qpi)), 1},
                         push);
    }
    if (n_chunks == 1) sequence_.timestamp("distances");
    const BufferRange partial =
        pieces > 1 ? BufferRange(partial_, 0, qn * pieces * uk * sizeof(GpuPair)) : results;
    sequence_.dispatch(*select, {dist, partial}, {uint32_t(pieces), uint32_t(qn), 1},
                       SelectPush{uint32_t(k), uint32_t(m), uint32_t(m), uint32_t(piece)});
    if (n_chunks == 1) sequence_.timestamp("top-k of " + std::to_string(pieces) + " pieces");
    if (pieces > 1) {
      const uint32_t entries = uint32_t(pieces * uk);
      sequence_.dispatch(*merge, {partial, results}, {1, uint32_t(qn), 1},
                         SelectPush{uint32_t(k), entries, 2 * entries, entries});
      if (n_chunks == 1) sequence_.timestamp("merge");
    }
  }
  if (n_chunks > 1)
    sequence_.timestamp("distances, top-k and merge, " + std::to_string(n_chunks) + " query chunks");
  sequence_.eval();
  times_ = sequence_.stageTimes();

  // --- read back ---------------------------------------------------------------------------
  const std::vector<GpuPair> raw =
      download<GpuPair>(context_, result_, n_chunks * result_chunk_bytes / sizeof(GpuPair));
  const uint64_t found = std::min(m, uk);
  for (uint64_t i = 0; i < n; ++i) {
    const uint64_t c = i / chunk;
    const GpuPair* p = raw.data() + c * result_chunk_bytes / sizeof(GpuPair) + (i - c * chunk) * uk;
    for (uint64_t j = 0; j < uk; ++j) {
      // The first min(m, k) entries are rows, by non-decreasing distance; the rest padding.
      const bool row_ok = j < found
                              ? p[j].i < m && p[j].d >= 0 && p[j].d < kInf && (j == 0 || p[j].d >= p[j - 1].d)
                              : p[j].i == kNone && p[j].d == kInf;
      if (!row_ok)
        throw std::logic_error("VulkanExactSearch: the device returned entry (" + std::to_string(p[j].d) +
                               ", " + std::to_string(p[j].i) + ") at rank " + std::to_string(j) +
                               " of query " + std::to_string(i) + " over " + std::to_string(m) +
                               " rows (an unwritten result?)");
      if (j < found) {
        out.rows[i * uk + j] = rows_[p[j].i];
        out.distances[i * uk + j] = p[j].d;
      }
    }
  }
  return out;
}

}  // namespace jaguar
