#include "retrieval/vulkan_votes.hpp"

#include <algorithm>
#include <jaguar/shaders.hpp>
#include <stdexcept>
#include <tuple>

#include "pipeline/matcher.hpp"
#include "runtime/error.hpp"
#include "runtime/shared_copies.hpp"

namespace jaguar {

namespace {

constexpr uint32_t kWorkgroup = 64;
constexpr uint64_t kRowBytes = 128;
constexpr uint64_t kVotesHead = 16;  // the vote count, padded to a uvec4

// The push constants of search/checked_votes.comp.
struct VotesPush {
  uint32_t features;
  uint32_t max_d2;
  uint32_t capacity;
  uint32_t row_first, row_end;          // the references of the bound piece of features
  uint32_t feature_base;                // the piece's first feature (row_start of row_first)
  uint32_t posting_first, posting_end;  // the bound piece of postings
};

// Bytes of one feature's signature or descriptor (the frame's, as the kernel reads them).
uint64_t featureBytes(bool signatures) { return signatures ? sizeof(uint64_t) : kRowBytes; }

// Bytes of one posting on the device: (row, feature), and with signatures the feature's
// signature after it, so that a frame feature's checks read one stretch of memory in order
// instead of a signature at a random place per posting.
uint64_t postingBytes(bool signatures) {
  return sizeof(InvertedFile::Posting) + (signatures ? sizeof(uint64_t) : 0);
}

}  // namespace

struct VulkanCheckedVotes::Copy {
  struct Piece {
    Buffer features;  // the descriptors of rows [row_first, row_end); with signatures, unread
    uint32_t row_first = 0, row_end = 0, feature_base = 0;
  };
  struct PostingPiece {
    Buffer postings;  // postings [first, end): whole words (with signatures, each followed by its)
    uint32_t first = 0, end = 0;
  };
  bool signatures = false;
  Buffer row_start;
  std::vector<Piece> pieces;
  std::vector<PostingPiece> posting_pieces;
};

bool VulkanCheckedVotes::fits(const DeviceInfo& device, const ReferenceDatabase& database, bool signatures) {
  const InvertedFile* inverted = database.invertedFile();
  if (!inverted || database.size() == 0 || database.size() >= (uint64_t(1) << 32)) return false;
  const uint64_t limit = device.max_storage_buffer_range;
  const bool by_signatures = signatures && database.hasSignatures();
  // A reference's descriptors in one piece of references; its signatures ride in its postings.
  const uint64_t per = by_signatures ? 0 : kRowBytes, per_posting = postingBytes(by_signatures);
  uint64_t features = 0;
  for (size_t r = 0; r < database.size(); ++r) {
    const uint64_t n = database.keypoints(r).size();
    if (n * per > limit) return false;
    features += n;
  }
  const auto postings = inverted->postings();
  if (features == 0 || features >= (uint64_t(1) << 32) || postings.size() >= (uint64_t(1) << 32))
    return false;
  for (uint32_t w = 0; w < inverted->words(); ++w)  // a word's postings within one binding
    if ((inverted->offset(w + 1) - inverted->offset(w)) * per_posting > limit) return false;
  // Half the device's memory at most: the frames' buffers and the other stages need the rest.
  const uint64_t total = postings.size() * per_posting + features * per + (database.size() + 1) * 4;
  return device.device_local_bytes == 0 || total <= device.device_local_bytes / 2;
}

size_t VulkanCheckedVotes::pieces() const { return copy_->pieces.size(); }
size_t VulkanCheckedVotes::postingPieces() const { return copy_->posting_pieces.size(); }
bool VulkanCheckedVotes::bySignatures() const { return copy_->signatures; }

VulkanCheckedVotes::VulkanCheckedVotes(Context& context, const ReferenceDatabase& database,
                                       uint64_t max_binding_bytes, bool signatures)
    : context_(context), source_(&database), inverted_(database.invertedFile()), sequence_(context) {
  if (!inverted_) throw std::invalid_argument("VulkanCheckedVotes: the database has no inverted file");
  if (!fits(context.device(), database, signatures))
    throw DeviceLimitError(
        "VulkanCheckedVotes: the references' postings and features exceed half the memory of " +
        context.device().name + ", or one reference's (or word's) one storage-buffer binding");
  const uint64_t device_limit = context.device().max_storage_buffer_range;
  const uint64_t limit = max_binding_bytes ? std::min(max_binding_bytes, device_limit) : device_limit;
  copy_ = copyOf(context, database, limit, signatures && database.hasSignatures());
  kernel_ = context.kernel(
      {"checked_votes",
       shaders::search_checked_votes,
       {Access::Read, Access::Read, Access::Read, Access::Read, Access::Read, Access::ReadWrite},
       sizeof(VotesPush),
       {kWorkgroup, 1, 1},
       {copy_->signatures ? 1u : 0u}});
}

std::shared_ptr<const VulkanCheckedVotes::Copy> VulkanCheckedVotes::copyOf(Context& context,
                                                                           const ReferenceDatabase& database,
                                                                           uint64_t limit, bool signatures) {
  static SharedCopies<std::tuple<const Context*, const ReferenceDatabase*, const void*, uint64_t, bool>, Copy>
      copies;
  return copies.get(
      std::make_tuple(&context, &database,
                      static_cast<const void*>(database.invertedFile()->postings().data()), limit,
                      signatures),
      [&] {
        auto copy = std::make_shared<Copy>();
        copy->signatures = signatures;
        const InvertedFile& inverted = *database.invertedFile();
        const auto postings = inverted.postings();
        std::vector<uint32_t> row_start(database.size() + 1, 0);
        for (size_t r = 0; r < database.size(); ++r)
          row_start[r + 1] = row_start[r] + uint32_t(database.keypoints(r).size());
        copy->row_start = Buffer(context, row_start.size() * 4, MemoryUsage::Device, "vote row starts");
        upload<uint32_t>(context, copy->row_start, row_start);
        // Postings in pieces of whole words (a frame feature's range lies in one).
        const uint64_t per_posting = postingBytes(signatures);
        std::vector<uint32_t> words;  // a piece's postings as the device takes them, with signatures
        std::vector<const uint64_t*> signature_rows;
        if (signatures)
          for (size_t r = 0; r < database.size(); ++r)
            signature_rows.push_back(database.signatures(r).data());
        for (uint32_t w = 0; w < inverted.words();) {
          const uint64_t first = inverted.offset(w);
          uint32_t e = w;
          while (e < inverted.words() && (inverted.offset(e + 1) - first) * per_posting <= limit) ++e;
          if (e == w) ++e;  // a word above a test's limit (fits() holds it to the device's)
          const uint64_t end = inverted.offset(e);
          w = e;
          if (end == first) continue;
          Copy::PostingPiece piece;
          piece.first = uint32_t(first);
          piece.end = uint32_t(end);
          piece.postings = Buffer(context, (end - first) * per_posting, MemoryUsage::Device, "vote postings");
          if (signatures) {
            words.resize(size_t(end - first) * 4);
            for (uint64_t p = first; p < end; ++p) {
              const InvertedFile::Posting& post = postings[p];
              const uint64_t g = signature_rows[post.row][post.feature];
              uint32_t* out = &words[size_t(p - first) * 4];
              out[0] = post.row;
              out[1] = post.feature;
              out[2] = uint32_t(g);
              out[3] = uint32_t(g >> 32);
            }
            upload<uint32_t>(context, piece.postings, words);
          } else {
            upload(context, piece.postings, postings.data() + first, (end - first) * per_posting);
          }
          copy->posting_pieces.push_back(std::move(piece));
        }
        if (copy->posting_pieces.empty()) {  // no postings: one empty piece, so that dispatches bind one
          Copy::PostingPiece piece;
          piece.postings = Buffer(context, 16, MemoryUsage::Device, "vote postings");
          copy->posting_pieces.push_back(std::move(piece));
        }
        if (signatures) {  // the signatures ride in the postings: one piece of every row, unread
          Copy::Piece piece;
          piece.row_end = uint32_t(database.size());
          piece.features = Buffer(context, 16, MemoryUsage::Device, "vote features (unread)");
          copy->pieces.push_back(std::move(piece));
          return copy;
        }
        // Descriptors in pieces of whole references, each within one binding.
        const uint64_t per = kRowBytes;
        for (uint32_t first = 0; first < database.size();) {
          uint32_t end = first;
          while (end < database.size() && uint64_t(row_start[end + 1] - row_start[first]) * per <= limit)
            ++end;
          if (end == first) ++end;  // a reference above a test's limit (fits() holds it to the device's)
          Copy::Piece piece;
          piece.row_first = uint32_t(first);
          piece.row_end = uint32_t(end);
          piece.feature_base = row_start[first];
          const uint64_t bytes = std::max<uint64_t>(uint64_t(row_start[end] - row_start[first]) * per, 16);
          piece.features = Buffer(context, bytes, MemoryUsage::Device, "vote descriptors");
          for (uint32_t r = first; r < end; ++r) {
            const uint64_t at = uint64_t(row_start[r] - row_start[first]) * per;
            const cv::Mat d = database.descriptors(r);
            if (d.rows == 0) continue;
            if (d.type() != CV_8U || d.cols != int(kRowBytes) || !d.isContinuous())
              throw std::invalid_argument(
                  "VulkanCheckedVotes: reference descriptors must be continuous N x 128 CV_8U");
            upload(context, piece.features, d.data, uint64_t(d.rows) * kRowBytes, at);
          }
          copy->pieces.push_back(std::move(piece));
          first = end;
        }
        return copy;
      });
}

std::vector<CheckedVote> VulkanCheckedVotes::collect(const cv::Mat& descriptors,
                                                     std::span<const uint32_t> words,
                                                     const CheckedVoteOptions& options,
                                                     std::span<const uint64_t> signatures) {
  options.check();
  times_.clear();
  const cv::Mat bytes = descriptorsAsBytes(descriptors, "VulkanCheckedVotes::collect");
  const uint32_t n = uint32_t(bytes.rows);
  if (words.size() != n)
    throw std::invalid_argument("VulkanCheckedVotes::collect: one word per descriptor needed");
  const bool hamming = copy_->signatures;
  if (hamming && signatures.size() != n)
    throw std::invalid_argument("VulkanCheckedVotes::collect: one signature per descriptor needed");
  if (n == 0) return {};
  // Each feature's postings, and room for a vote per posting at most.
  std::vector<uint32_t> ranges(size_t(n) * 2);
  uint64_t capacity = 0;
  for (uint32_t i = 0; i < n; ++i) {
    const auto [first, last] = inverted_->checkedRange(words[i], options);
    ranges[2 * i] = uint32_t(first);
    ranges[2 * i + 1] = uint32_t(last);
    capacity += last - first;
  }
  const uint64_t vote_bytes = kVotesHead + std::max<uint64_t>(capacity, 1) * 16;
  if (vote_bytes > context_.device().max_storage_buffer_range || capacity >= (uint64_t(1) << 32))
    throw DeviceLimitError("VulkanCheckedVotes::collect: room for " + std::to_string(capacity) +
                           " votes exceeds one storage-buffer binding on " + context_.device().name);
  // The frame's signatures, or its descriptors.
  const uint64_t frame_bytes = uint64_t(n) * featureBytes(hamming), range_bytes = uint64_t(n) * 8;
  ensureCapacity(context_, frame_, frame_bytes, "vote frame features");
  ensureCapacity(context_, ranges_, range_bytes, "vote ranges");
  ensureCapacity(context_, votes_, vote_bytes, "votes");
  upload(context_, frame_, hamming ? static_cast<const void*>(signatures.data()) : bytes.data, frame_bytes);
  upload<uint32_t>(context_, ranges_, ranges);
  const int max_d2 = options.maxSquaredDistance(hamming);
  sequence_.begin();
  sequence_.fill(BufferRange(votes_, 0, kVotesHead), 0);
  sequence_.timestamp("start");
  for (const Copy::PostingPiece& postings : copy_->posting_pieces)
    for (const Copy::Piece& piece : copy_->pieces)
      sequence_.dispatch(
          *kernel_,
          {BufferRange(frame_, 0, frame_bytes), BufferRange(ranges_, 0, range_bytes), postings.postings,
           copy_->row_start, piece.features, BufferRange(votes_, 0, vote_bytes)},
          kernel_->gridFor(n),
          VotesPush{n, uint32_t(max_d2), uint32_t(capacity), piece.row_first, piece.row_end,
                    piece.feature_base, postings.first, postings.end});
  sequence_.timestamp("checked votes");
  sequence_.eval();
  times_ = sequence_.stageTimes();
  const uint32_t count = download<uint32_t>(context_, votes_, 1)[0];
  if (count > capacity) throw std::logic_error("VulkanCheckedVotes: more votes than postings");
  const std::vector<uint32_t> raw = download<uint32_t>(context_, votes_, size_t(count) * 4, kVotesHead);
  // (row, feature, query, d2) in the order the invocations finished: by query, then row, as
  // the CPU gives them, with the CPU's worth of each. A counting sort by query (a frame's
  // features are few, its votes many: they grow with the index), then each feature's few votes
  // by row.
  std::vector<uint32_t> start(size_t(n) + 1, 0);
  for (uint32_t v = 0; v < count; ++v) {
    const uint32_t query = raw[size_t(v) * 4 + 2];
    if (query >= n) throw std::logic_error("VulkanCheckedVotes: a vote of a feature the frame does not have");
    ++start[query + 1];
  }
  for (uint32_t q = 0; q < n; ++q) start[q + 1] += start[q];
  std::vector<uint32_t> next(start.begin(), start.end() - 1);
  std::vector<CheckedVote> votes(count);
  for (uint32_t v = 0; v < count; ++v) {
    const uint32_t* e = &raw[size_t(v) * 4];
    votes[next[e[2]]++] = {e[0], e[1], e[2], inverted_->voteValue(words[e[2]], int(e[3]), options, hamming)};
  }
  for (uint32_t q = 0; q < n; ++q)
    std::sort(votes.begin() + start[q], votes.begin() + start[q + 1],
              [](const CheckedVote& a, const CheckedVote& b) { return a.row < b.row; });
  // One vote per frame feature and row, as on the CPU, even were a word's postings of a row
  // not together (the inverted file keeps them so): the best, the first feature among equals.
  size_t kept = 0;
  for (size_t v = 0; v < votes.size(); ++v) {
    if (kept > 0 && votes[kept - 1].query == votes[v].query && votes[kept - 1].row == votes[v].row) {
      CheckedVote& k = votes[kept - 1];
      if (votes[v].value > k.value || (votes[v].value == k.value && votes[v].feature < k.feature))
        k = votes[v];
      continue;
    }
    votes[kept++] = votes[v];
  }
  votes.resize(kept);
  return votes;
}

}  // namespace jaguar
