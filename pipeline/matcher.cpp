#include "pipeline/matcher.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <jaguar/shaders.hpp>
#include <opencv2/features2d.hpp>
#include <stdexcept>
#include <thread>

#include "runtime/error.hpp"

namespace jaguar {

namespace {

// The push constants of match/bf_knn2*.comp and match/knn2_merge.comp.
struct KnnPush {
  uint32_t query_count, work_base;
};
struct MergePush {
  uint32_t query_count, stride, item_base;
};

constexpr uint64_t kFloatRowBytes = kDescriptorLength * sizeof(float);
constexpr uint64_t kByteRowBytes = kDescriptorLength;
constexpr uint32_t kNoIndex = 0xFFFFFFFFu;  // NONE in the shaders
constexpr uint32_t kMergeWorkgroup = 64;
// Query chunks start at multiples of this many rows, so that the result ranges bound per
// chunk (16 bytes a query) start at multiples of 256 bytes, the largest
// minStorageBufferOffsetAlignment the spec allows.
constexpr uint64_t kQueryAlign = 16;
constexpr uint32_t kPoison = 0xDEADBEEFu;

// Layouts shared with shaders/match/*.comp (std430).
struct GpuNearest2 {
  float d1, d2;
  uint32_t i1, i2;
};
struct WorkItem {
  uint32_t begin, end, out_offset, index_offset;
};
struct MergeItem {
  uint32_t first, count, out_offset, unused;
};
static_assert(sizeof(GpuNearest2) == 16 && sizeof(WorkItem) == 16 && sizeof(MergeItem) == 16);
// The byte kernel reads element 4w + k from byte k of uint w: a CV_8U row as it lies in memory.
static_assert(std::endian::native == std::endian::little);

std::string describeMat(const cv::Mat& m) {
  return std::to_string(m.rows) + "x" + std::to_string(m.cols) + " " + cv::typeToString(m.type());
}

// The descriptors as bytes when every value is an integer in 0..255 (the byte kernel's exact
// domain): a conversion and a comparison with its round trip, both vectorised by OpenCV.
bool asBytes(const cv::Mat& f, cv::Mat& bytes) {
  f.convertTo(bytes, CV_8U);  // rounds and saturates: anything else does not survive
  if (f.empty()) return true;
  cv::Mat back, differ;
  bytes.convertTo(back, CV_32F);
  cv::compare(f, back, differ, cv::CMP_NE);
  return cv::countNonZero(differ) == 0;
}

}  // namespace

void MatchOptions::check() const {
  if (!(ratio > 0.0f && ratio <= 1.0f))
    throw std::invalid_argument("MatchOptions::ratio must lie in (0, 1] (Lowe: 0.8), got " +
                                std::to_string(ratio));
}

namespace {
void requireDescriptors(const cv::Mat& d, const char* what) {
  if (d.dims != 2 || d.cols != kDescriptorLength || (d.type() != CV_32FC1 && d.type() != CV_8UC1))
    throw std::invalid_argument(std::string(what) + " descriptors must be CV_32FC1 or CV_8UC1 with " +
                                std::to_string(kDescriptorLength) + " columns, one row each; got " +
                                describeMat(d));
}
}  // namespace

cv::Mat descriptorsAsBytes(const cv::Mat& d, const char* what) {
  if (d.empty()) return cv::Mat(0, kDescriptorLength, CV_8U);
  requireDescriptors(d, what);
  if (d.type() == CV_8UC1) return d.isContinuous() ? d : d.clone();
  cv::Mat bytes;
  d.convertTo(bytes, CV_8U);
  return bytes;
}

cv::Mat descriptorsAsFloat(const cv::Mat& d, const char* what) {
  if (d.empty()) return cv::Mat(0, kDescriptorLength, CV_32F);
  requireDescriptors(d, what);
  cv::Mat f;
  if (d.type() == CV_8UC1) {
    d.convertTo(f, CV_32F);
  } else {
    f = d.isContinuous() ? d : d.clone();
    if (!cv::checkRange(f))
      throw std::invalid_argument(std::string(what) + " descriptors contain NaN or infinite values");
  }
  return f;
}

std::vector<cv::DMatch> ratioTest(const std::vector<NearestTwo>& nearest, const MatchOptions& options) {
  options.check();
  std::vector<cv::DMatch> matches;
  for (size_t i = 0; i < nearest.size(); ++i) {
    const NearestTwo& n = nearest[i];
    // A missing second neighbour has distance +inf: the nearest passes.
    if (n.best != NearestTwo::kNone && n.best_distance < options.ratio * n.second_distance)
      matches.emplace_back(static_cast<int>(i), n.best, n.best_distance);
  }
  return matches;
}

// ---------------------------------------------------------------------------------------
// DescriptorMatcher

std::vector<std::vector<NearestTwo>> DescriptorMatcher::nearestTwoBatch(const cv::Mat& query,
                                                                        const std::vector<cv::Mat>& trains) {
  std::vector<std::vector<NearestTwo>> out;
  std::vector<StageTime> total;
  for (const cv::Mat& train : trains) {
    out.push_back(nearestTwo(query, train));
    accumulateStageTimes(total, times_);
  }
  times_ = total;
  return out;
}

std::vector<cv::DMatch> DescriptorMatcher::match(const cv::Mat& query, const cv::Mat& train,
                                                 const MatchOptions& options) {
  options.check();
  return ratioTest(nearestTwo(query, train), options);
}

std::vector<std::vector<cv::DMatch>> DescriptorMatcher::matchBatch(const cv::Mat& query,
                                                                   const std::vector<cv::Mat>& trains,
                                                                   const MatchOptions& options) {
  options.check();
  std::vector<std::vector<cv::DMatch>> out;
  for (const auto& nearest : nearestTwoBatch(query, trains)) out.push_back(ratioTest(nearest, options));
  return out;
}

// ---------------------------------------------------------------------------------------
// CpuMatcher

std::vector<NearestTwo> CpuMatcher::nearestTwo(const cv::Mat& query, const cv::Mat& train) {
  const cv::Mat q = descriptorsAsFloat(query, "query"), t = descriptorsAsFloat(train, "train");
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<NearestTwo> out(q.rows);
  // knnMatch returns without touching its output when either set is empty.
  if (q.rows > 0 && t.rows > 0) {
    std::vector<std::vector<cv::DMatch>> knn;
    cv::BFMatcher(cv::NORM_L2).knnMatch(q, t, knn, 2);
    for (const auto& list : knn) {
      if (list.empty()) continue;
      NearestTwo& n = out.at(list[0].queryIdx);
      n.best = list[0].trainIdx;
      n.best_distance = list[0].distance;
      if (list.size() > 1) {
        n.second = list[1].trainIdx;
        n.second_distance = list[1].distance;
      }
    }
  }
  times_ = {{"knnMatch", msSince(t0)}};
  return out;
}

// ---------------------------------------------------------------------------------------
// VulkanMatcher

MatcherShape MatcherShape::forDevice(const DeviceInfo& device) {
  MatcherShape s;
  if (device.isCpu()) {
    // Lavapipe loads per lane, so bytes (4x fewer loads than floats) and 8 queries per
    // invocation sharing each train row pay most (`jaguar-bench match`, docs/performance.md);
    // 16 spill out of L1. Shared-memory tiles only add barriers there. Workgroups of one
    // subgroup keep a thousand queries in enough workgroups for its one thread per core.
    s.workgroup = 8;
    s.queries_per_invocation = 8;
    s.tile_rows = 0;
    s.byte_kernel = true;
    s.target_workgroups = 4 * std::max(1u, std::thread::hardware_concurrency());
    s.min_piece_rows = 256;
  }
  return s;
}

void MatcherShape::check() const {
  if (workgroup < 1 || workgroup > 1024)
    throw std::invalid_argument("MatcherShape::workgroup must lie in [1, 1024]");
  if (queries_per_invocation < 1 || queries_per_invocation > 16)
    throw std::invalid_argument("MatcherShape::queries_per_invocation must lie in [1, 16]");
  if (tile_rows > 64) throw std::invalid_argument("MatcherShape::tile_rows must be at most 64");
  if (target_workgroups < 1) throw std::invalid_argument("MatcherShape::target_workgroups must be positive");
  if (min_piece_rows < 1) throw std::invalid_argument("MatcherShape::min_piece_rows must be positive");
  if (max_binding_bytes != 0 && max_binding_bytes < 16 * kFloatRowBytes)
    throw std::invalid_argument(
        "MatcherShape::max_binding_bytes must be 0 (the device's limit) or at least " +
        std::to_string(16 * kFloatRowBytes));
}

VulkanMatcher::VulkanMatcher(Context& context)
    : VulkanMatcher(context, MatcherShape::forDevice(context.device())) {}

VulkanMatcher::VulkanMatcher(Context& context, const MatcherShape& shape)
    : context_(context), shape_(shape), sequence_(context) {
  shape_.check();
  const DeviceInfo& dev = context.device();
  if (uint64_t(shape_.tile_rows) * kFloatRowBytes > dev.max_compute_shared_memory_size)
    throw DeviceLimitError("VulkanMatcher: a tile of " + std::to_string(shape_.tile_rows) +
                           " train rows needs " + std::to_string(shape_.tile_rows * kFloatRowBytes) +
                           " bytes of shared memory; " + dev.name + " has " +
                           std::to_string(dev.max_compute_shared_memory_size));
  // The outputs are declared ReadWrite although the shaders only write them: the validation
  // layer's synchronization checks count a writeonly (NonReadable member) storage buffer as
  // read too, and would flag the kernel's write after the poison fill.
  const std::vector<Access> knn_access = {Access::Read, Access::Read, Access::Read, Access::ReadWrite};
  const std::array<uint32_t, 3> wg{shape_.workgroup, 1, 1};
  knn_float_ = context.kernel({"bf_knn2",
                               shaders::match_bf_knn2,
                               knn_access,
                               sizeof(KnnPush),
                               wg,
                               {shape_.queries_per_invocation, shape_.tile_rows}});
  if (shape_.byte_kernel)
    knn_bytes_ = context.kernel({"bf_knn2_u8",
                                 shaders::match_bf_knn2_u8,
                                 knn_access,
                                 sizeof(KnnPush),
                                 wg,
                                 {shape_.queries_per_invocation}});
  merge_ = context.kernel({"knn2_merge",
                           shaders::match_knn2_merge,
                           {Access::Read, Access::Read, Access::ReadWrite},
                           sizeof(MergePush),
                           {kMergeWorkgroup, 1, 1},
                           {}});
}

std::vector<NearestTwo> VulkanMatcher::nearestTwo(const cv::Mat& query, const cv::Mat& train) {
  return nearestTwoBatch(query, {train}).front();
}

namespace {

// `d` (N x 128, CV_8U or CV_32F) as bytes into `bytes` where every value is one, as SIFT's
// are: byte rows as they are (the index's descriptors: no float copy to make and check), float
// rows where they survive the conversion. False where some value does not.
bool descriptorBytes(const cv::Mat& d, const char* what, cv::Mat& bytes) {
  if (d.empty() || d.type() == CV_8UC1) {
    bytes = descriptorsAsBytes(d, what);
    return true;
  }
  return asBytes(descriptorsAsFloat(d, what), bytes);
}

}  // namespace

std::vector<std::vector<NearestTwo>> VulkanMatcher::nearestTwoBatch(const cv::Mat& query,
                                                                    const std::vector<cv::Mat>& trains) {
  // Bytes when every value allows: a quarter of the uploads and of the kernel's loads.
  const uint64_t n_sets = trains.size();
  cv::Mat q;
  std::vector<cv::Mat> sets(n_sets);
  bool bytes = static_cast<bool>(knn_bytes_) && descriptorBytes(query, "query", q);
  for (uint64_t s = 0; bytes && s < n_sets; ++s) bytes = descriptorBytes(trains[s], "train", sets[s]);
  if (!bytes) {
    q = descriptorsAsFloat(query, "query");
    for (uint64_t s = 0; s < n_sets; ++s) sets[s] = descriptorsAsFloat(trains[s], "train");
  }
  const uint64_t n_queries = static_cast<uint64_t>(q.rows);
  std::vector<std::vector<NearestTwo>> out(n_sets, std::vector<NearestTwo>(n_queries));
  times_.clear();

  // Train sets one after another in one buffer; set s starts at row set_begin[s].
  std::vector<uint64_t> set_begin(n_sets + 1, 0);
  for (uint64_t s = 0; s < n_sets; ++s) set_begin[s + 1] = set_begin[s] + static_cast<uint64_t>(sets[s].rows);
  const uint64_t n_train = set_begin[n_sets];
  if (n_queries == 0 || n_train == 0) return out;
  if (n_train > (1ull << 31))
    throw std::invalid_argument("VulkanMatcher: more than 2^31 train descriptors in one call");
  const DeviceInfo& dev = context_.device();
  if (n_sets > dev.max_compute_workgroup_count[1])
    throw std::invalid_argument("VulkanMatcher: more than " +
                                std::to_string(dev.max_compute_workgroup_count[1]) +
                                " train sets in one batch");

  const Kernel& knn = bytes ? *knn_bytes_ : *knn_float_;
  const uint64_t row_bytes = bytes ? kByteRowBytes : kFloatRowBytes;

  // --- plan ------------------------------------------------------------------------------
  // Ranges bound at once stay within maxStorageBufferRange: the train rows in windows, the
  // queries in chunks. Each train set is cut into pieces (for parallelism, and to fit a
  // window); a piece is one workgroup row of its window's dispatch and writes its own partial
  // result, and knn2_merge combines the pieces of each set. When every set is one piece, the
  // results go straight out and there is no merge.
  const uint64_t limit = shape_.max_binding_bytes
                             ? std::min(shape_.max_binding_bytes, dev.max_storage_buffer_range)
                             : dev.max_storage_buffer_range;
  // Windows start at a row whose offset meets minStorageBufferOffsetAlignment.
  const uint64_t align_rows = std::max<uint64_t>(1, dev.min_storage_buffer_offset_alignment / row_bytes);
  const uint64_t window_rows = limit / row_bytes;
  const uint64_t piece_limit = window_rows - (align_rows - 1);  // fits a window from any row
  const uint64_t per_group = uint64_t(shape_.workgroup) * shape_.queries_per_invocation;
  uint64_t chunk =
      std::min({n_queries, window_rows, uint64_t(dev.max_compute_workgroup_count[0]) * per_group});

  uint64_t filled_sets = 0;
  for (const cv::Mat& t : sets) filled_sets += t.rows > 0;
  const uint64_t splits =
      std::max<uint64_t>(1, ceilDiv(shape_.target_workgroups, ceilDiv(chunk, per_group) * filled_sets));
  struct Piece {
    uint64_t set, begin, end;  // train rows [begin, end) of the whole buffer
  };
  std::vector<Piece> pieces;
  std::vector<MergeItem> merges;  // one per non-empty set
  for (uint64_t s = 0; s < n_sets; ++s) {
    const uint64_t rows = set_begin[s + 1] - set_begin[s];
    if (rows == 0) continue;
    const uint64_t n =
        std::max(ceilDiv(rows, piece_limit), std::min(splits, ceilDiv(rows, shape_.min_piece_rows)));
    const uint64_t step = ceilDiv(rows, n);
    merges.push_back({static_cast<uint32_t>(pieces.size()), 0, 0, 0});
    for (uint64_t a = 0; a < rows; a += step)
      pieces.push_back({s, set_begin[s] + a, set_begin[s] + std::min(rows, a + step)});
    merges.back().count = static_cast<uint32_t>(pieces.size()) - merges.back().first;
  }
  const bool direct = pieces.size() == merges.size();

  // Per chunk: results n_sets x chunk_pad entries, partials pieces x chunk_pad entries.
  const uint64_t slots = direct ? n_sets : std::max<uint64_t>(n_sets, pieces.size());
  const uint64_t max_chunk = limit / sizeof(GpuNearest2) / slots / kQueryAlign * kQueryAlign;
  chunk = std::min(chunk, max_chunk);
  if (chunk < n_queries) chunk = chunk / kQueryAlign * kQueryAlign;  // chunks start aligned
  if (chunk == 0)
    throw DeviceLimitError("VulkanMatcher: " + std::to_string(slots) + " partial results per query exceed " +
                           "maxStorageBufferRange (" + std::to_string(limit) + " bytes) on " + dev.name +
                           "; match against fewer train sets at once");
  const uint64_t chunk_pad = ceilDiv(chunk, kQueryAlign) * kQueryAlign;
  const uint64_t n_chunks = ceilDiv(n_queries, chunk);

  struct Window {
    uint64_t begin, end;  // train rows bound
    uint32_t first_item, items;
  };
  std::vector<Window> windows;
  std::vector<WorkItem> items;
  for (uint64_t p = 0; p < pieces.size(); ++p) {
    const Piece& piece = pieces[p];
    if (windows.empty() || piece.end - windows.back().begin > window_rows ||
        windows.back().items == dev.max_compute_workgroup_count[1]) {
      const uint64_t begin = piece.begin / align_rows * align_rows;
      windows.push_back({begin, begin, static_cast<uint32_t>(items.size()), 0});
    }
    Window& w = windows.back();
    w.end = piece.end;
    ++w.items;
    const uint64_t slot = direct ? piece.set : p;
    items.push_back({static_cast<uint32_t>(piece.begin - w.begin), static_cast<uint32_t>(piece.end - w.begin),
                     static_cast<uint32_t>(slot * chunk_pad),
                     static_cast<uint32_t>(w.begin - set_begin[piece.set])});  // wraps: t - set start
  }
  for (MergeItem& m : merges) m.out_offset = static_cast<uint32_t>(pieces[m.first].set * chunk_pad);
  const uint32_t merge_base = static_cast<uint32_t>(items.size());

  // --- buffers -----------------------------------------------------------------------------
  const uint64_t result_chunk_bytes = n_sets * chunk_pad * sizeof(GpuNearest2);
  const uint64_t partial_bytes = pieces.size() * chunk_pad * sizeof(GpuNearest2);
  ensureCapacity(context_, queries_, n_queries * row_bytes, "match queries");
  ensureCapacity(context_, train_, n_train * row_bytes, "match train");
  ensureCapacity(context_, plan_, (items.size() + merges.size()) * sizeof(WorkItem), "match plan");
  ensureCapacity(context_, result_, n_chunks * result_chunk_bytes, "match results");
  if (!direct) ensureCapacity(context_, partial_, partial_bytes, "match partials");
  upload(context_, queries_, q.data, n_queries * row_bytes);
  for (uint64_t s = 0; s < n_sets; ++s)
    if (sets[s].rows > 0)
      upload(context_, train_, sets[s].data, sets[s].rows * row_bytes, set_begin[s] * row_bytes);
  upload(context_, plan_, items.data(), items.size() * sizeof(WorkItem));
  if (!direct)
    upload(context_, plan_, merges.data(), merges.size() * sizeof(MergeItem), merge_base * sizeof(WorkItem));

  // --- record ------------------------------------------------------------------------------
  sequence_.begin();
  // Poison: an entry no kernel writes decodes as an impossible index and throws below.
  sequence_.fill(BufferRange(result_, 0, n_chunks * result_chunk_bytes), kPoison);
  sequence_.timestamp("start");
  for (uint64_t c = 0; c < n_chunks; ++c) {
    const uint64_t q0 = c * chunk, qn = std::min(chunk, n_queries - q0);
    const BufferRange queries(queries_, q0 * row_bytes, qn * row_bytes);
    const BufferRange results(result_, c * result_chunk_bytes, result_chunk_bytes);
    const BufferRange partials = direct ? results : BufferRange(partial_, 0, partial_bytes);
    for (const Window& w : windows) {
      const KnnPush push{static_cast<uint32_t>(qn), w.first_item};
      sequence_.dispatch(
          knn,
          {queries, BufferRange(train_, w.begin * row_bytes, (w.end - w.begin) * row_bytes), plan_, partials},
          {static_cast<uint32_t>(ceilDiv(qn, per_group)), w.items, 1}, push);
    }
    if (n_chunks == 1) sequence_.timestamp(bytes ? "nearest two (bytes)" : "nearest two");
    if (!direct) {
      const MergePush push{static_cast<uint32_t>(qn), static_cast<uint32_t>(chunk_pad), merge_base};
      sequence_.dispatch(
          *merge_, {partials, plan_, results},
          {static_cast<uint32_t>(ceilDiv(qn, kMergeWorkgroup)), static_cast<uint32_t>(merges.size()), 1},
          push);
      if (n_chunks == 1) sequence_.timestamp("merge");
    }
  }
  if (n_chunks > 1)
    sequence_.timestamp("nearest two and merge, " + std::to_string(n_chunks) + " query chunks");
  sequence_.eval();
  times_ = sequence_.stageTimes();

  // --- read back ---------------------------------------------------------------------------
  const std::vector<GpuNearest2> raw =
      download<GpuNearest2>(context_, result_, n_chunks * n_sets * chunk_pad);
  for (uint64_t s = 0; s < n_sets; ++s) {
    const uint64_t rows = set_begin[s + 1] - set_begin[s];
    if (rows == 0) continue;
    for (uint64_t i = 0; i < n_queries; ++i) {
      const uint64_t c = i / chunk;
      const GpuNearest2& r = raw[c * n_sets * chunk_pad + s * chunk_pad + (i - c * chunk)];
      // Finite inputs always have a nearest, and a second when there are two rows.
      if (r.i1 >= rows || (rows > 1 ? r.i2 >= rows : r.i2 != kNoIndex))
        throw std::logic_error("VulkanMatcher: the device returned train rows " + std::to_string(r.i1) +
                               ", " + std::to_string(r.i2) + " for query " + std::to_string(i) +
                               " against a set of " + std::to_string(rows) + " rows (an unwritten result?)");
      NearestTwo& n = out[s][i];
      n.best = static_cast<int>(r.i1);
      n.best_distance = std::sqrt(r.d1);  // float sqrt of the same float, as OpenCV's batchDistance
      if (r.i2 != kNoIndex) {
        n.second = static_cast<int>(r.i2);
        n.second_distance = std::sqrt(r.d2);
      }
    }
  }
  return out;
}

}  // namespace jaguar
