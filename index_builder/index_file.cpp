#include "index_builder/index_file.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <functional>
#include <random>
#include <stdexcept>
#include <type_traits>

#include "pipeline/byte_writer.hpp"
#include "pipeline/parallel.hpp"
#include "retrieval/lsh.hpp"

namespace jaguar {
namespace {

constexpr char kMagic[8] = {'J', 'A', 'G', 'U', 'A', 'R', 'I', 'X'};
constexpr uint32_t kFormatVersion = 2;  // 2: a metadata string per reference
constexpr uint64_t kHeaderBytes = 64;
constexpr uint64_t kAlign = 64;
constexpr uint64_t kTableEntryBytes = 32;  // name[8], offset, length, checksum
const char* const kSectionNames[] = {"encoding", "refs", "fisher", "lsh", "keypts", "descs"};
constexpr uint32_t kFlagSearchable = 1;
constexpr char kJournalMagic[8] = {'J', 'A', 'G', 'U', 'A', 'R', 'A', 'D'};
constexpr uint32_t kJournalVersion = 1;
constexpr uint64_t kJournalHeaderBytes = 32;  // magic, version, 0, the file's table checksum, generation
constexpr uint64_t kRecordHeaderBytes = 16;   // payload length, payload checksum

static_assert(std::is_trivially_copyable_v<Keypoint> && sizeof(Keypoint) == 24,
              "keypoints are stored as their in-memory records");

uint64_t alignUp(uint64_t v) { return (v + kAlign - 1) / kAlign * kAlign; }

std::string sysError(const std::string& what) { return what + ": " + std::strerror(errno); }

// Throws std::invalid_argument for metadata over kMaxMetadataBytes, before any byte is written.
void requireMetadataSize(const ReferenceInfo& info) {
  if (info.metadata.size() > kMaxMetadataBytes)
    throw std::invalid_argument("reference " + info.id + ": metadata of " +
                                std::to_string(info.metadata.size()) + " bytes; at most " +
                                std::to_string(kMaxMetadataBytes) + " are allowed");
}

void syncDirectory(const std::filesystem::path& dir) {
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

// --- byte building -------------------------------------------------------------------------

class Parser {
 public:
  Parser(std::span<const uint8_t> b, std::string where) : bytes(b), where_(std::move(where)) {}
  template <class T>
  T get() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, bytes.data() + at, sizeof(T));
    at += sizeof(T);
    return v;
  }
  std::string getString() {
    const uint32_t n = get<uint32_t>();
    need(n);
    std::string s(reinterpret_cast<const char*>(bytes.data() + at), n);
    at += n;
    return s;
  }
  /// n values of T (copied: the bytes need not be aligned for T).
  template <class T>
  std::vector<T> getArray(uint64_t n) {
    if (n > (bytes.size() - at) / sizeof(T)) fail("ends early");
    std::vector<T> v(n);
    std::memcpy(v.data(), bytes.data() + at, n * sizeof(T));
    at += n * sizeof(T);
    return v;
  }
  void need(uint64_t n) const {
    if (bytes.size() - at < n) fail("ends early");
  }
  [[noreturn]] void fail(const std::string& problem) const {
    throw std::runtime_error(where_ + ": " + problem);
  }
  std::span<const uint8_t> bytes;
  size_t at = 0;

 private:
  std::string where_;
};

// --- writing -------------------------------------------------------------------------------

// A file written through one descriptor, counting bytes (for the test hook).
class Output {
 public:
  Output(const std::string& path, const IndexWriteOptions& options) : path_(path), options_(options) {
    fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd_ < 0) throw std::runtime_error(sysError("cannot create " + path));
  }
  ~Output() {
    if (fd_ >= 0) ::close(fd_);
  }
  void write(const void* data, uint64_t bytes) {
    const auto* p = static_cast<const uint8_t*>(data);
    while (bytes > 0) {
      uint64_t n = std::min<uint64_t>(bytes, 1 << 24);
      if (options_.fail_after_bytes) {
        if (written_ >= options_.fail_after_bytes)
          throw std::runtime_error("writing " + path_ + ": interrupted after " + std::to_string(written_) +
                                   " bytes (IndexWriteOptions::fail_after_bytes)");
        n = std::min(n, options_.fail_after_bytes - written_);
      }
      const ssize_t w = ::write(fd_, p, n);
      if (w < 0) {
        if (errno == EINTR) continue;
        throw std::runtime_error(sysError("writing " + path_));
      }
      p += w;
      bytes -= uint64_t(w);
      written_ += uint64_t(w);
    }
  }
  void padTo(uint64_t offset) {
    static const uint8_t zeros[kAlign] = {};
    if (offset > written_) write(zeros, offset - written_);
  }
  uint64_t written() const { return written_; }
  void syncAndClose() {
    if (::fsync(fd_) != 0) throw std::runtime_error(sysError("flushing " + path_));
    const int fd = fd_;
    fd_ = -1;
    if (::close(fd) != 0) throw std::runtime_error(sysError("closing " + path_));
  }

 private:
  std::string path_;
  IndexWriteOptions options_;
  int fd_ = -1;
  uint64_t written_ = 0;
};

// Descriptors of an entry as contiguous bytes.
cv::Mat descriptorBytes(const ReferenceEntry& e) {
  const cv::Mat& d = e.descriptors;
  if (d.empty()) return cv::Mat(0, 128, CV_8U);
  if (d.cols != 128 || (d.type() != CV_8UC1 && d.type() != CV_32FC1))
    throw std::invalid_argument("reference " + e.info.id +
                                ": descriptors must be CV_8U or CV_32F with 128 columns");
  if (size_t(d.rows) != e.keypoints.size())
    throw std::invalid_argument("reference " + e.info.id + ": " + std::to_string(d.rows) +
                                " descriptors for " + std::to_string(e.keypoints.size()) + " keypoints");
  if (d.type() == CV_8UC1 && d.isContinuous()) return d;  // as the builder keeps them: no copy
  cv::Mat b;
  d.convertTo(b, CV_8U);  // SIFT descriptors are integers 0..255: exact
  return b;
}

}  // namespace

namespace {

// checksum64 over bytes that arrive in pieces: multiply-xorshift over 64-bit words, then the
// tail and the length.
class Checksum {
 public:
  void add(std::span<const uint8_t> bytes) {
    size_t i = 0;
    if (pending_ > 0) {  // complete a word split between pieces
      const size_t take = std::min(8 - pending_, bytes.size());
      std::memcpy(word_bytes_ + pending_, bytes.data(), take);
      pending_ += take;
      i = take;
      if (pending_ == 8) {
        mix(word());
        pending_ = 0;
      }
    }
    for (; i + 8 <= bytes.size(); i += 8) {
      uint64_t w;
      std::memcpy(&w, bytes.data() + i, 8);
      mix(w);
    }
    if (i < bytes.size()) {  // fewer than 8 left, and pending_ is 0 here
      pending_ = bytes.size() - i;
      std::memcpy(word_bytes_, bytes.data() + i, pending_ & 7);
    }
    length_ += bytes.size();
  }
  uint64_t finish() const {
    uint64_t tail = 0;
    std::memcpy(&tail, word_bytes_, pending_);
    uint64_t h = (h_ ^ tail ^ (length_ << 56)) * kMul;
    return h ^ (h >> 32);
  }

 private:
  static constexpr uint64_t kMul = 0x9E3779B97F4A7C15ull;
  void mix(uint64_t w) {
    h_ = (h_ ^ w) * kMul;
    h_ ^= h_ >> 29;
  }
  uint64_t word() const {
    uint64_t w;
    std::memcpy(&w, word_bytes_, 8);
    return w;
  }
  uint64_t h_ = 0x243F6A8885A308D3ull, length_ = 0;
  uint8_t word_bytes_[8] = {};
  size_t pending_ = 0;
};

}  // namespace

uint64_t checksum64(std::span<const uint8_t> bytes) {
  Checksum c;
  c.add(bytes);
  return c.finish();
}

void writeIndex(const std::string& path, const IndexContents& c, const IndexWriteOptions& options) {
  c.model.check();
  const size_t n = c.references.size();
  const int dims = c.model.fisherDims();
  if (size_t(c.fisher.rows()) != n || (n > 0 && c.fisher.cols() != dims))
    throw std::invalid_argument("writeIndex: " + std::to_string(c.fisher.rows()) + " x " +
                                std::to_string(c.fisher.cols()) + " Fisher vectors for " + std::to_string(n) +
                                " references of " + std::to_string(dims) + " dims");
  {
    std::vector<std::string> ids;
    for (const ReferenceEntry& e : c.references) ids.push_back(e.info.id);
    std::sort(ids.begin(), ids.end());
    const auto dup = std::adjacent_find(ids.begin(), ids.end());
    if (dup != ids.end()) throw std::invalid_argument("writeIndex: duplicate reference id \"" + *dup + "\"");
  }

  // Small sections in memory; the large ones stream from their sources.
  const std::vector<uint8_t> encoding = c.model.serialize();
  ByteWriter refs;
  refs.put(uint64_t(n));
  uint64_t first = 0;
  std::vector<cv::Mat> descs(n);
  for (size_t i = 0; i < n; ++i) {
    const ReferenceEntry& e = c.references[i];
    descs[i] = descriptorBytes(e);
    requireMetadataSize(e.info);
    refs.putString(e.info.id);
    refs.putString(e.info.name);
    refs.put(int32_t(e.info.width));
    refs.put(int32_t(e.info.height));
    refs.put(first);
    refs.put(uint64_t(e.keypoints.size()));
    refs.put(uint32_t(e.info.searchable ? kFlagSearchable : 0));
    refs.putString(e.info.metadata);
    first += e.keypoints.size();
  }

  const bool voting = !c.vocabulary.empty() || !c.inverted.empty();
  if (voting && (c.vocabulary.empty() || c.inverted.empty()))
    throw std::invalid_argument("writeIndex: a vocabulary needs its inverted file and the reverse");
  if (voting)
    for (const ReferenceEntry& e : c.references)
      if (e.words.size() != e.keypoints.size())
        throw std::invalid_argument("reference " + e.info.id + ": " + std::to_string(e.words.size()) +
                                    " words for " + std::to_string(e.keypoints.size()) + " keypoints");

  // Every keypoint's signature in its word: the entries' own, or computed here.
  std::vector<std::vector<uint64_t>> computed(voting ? n : 0);
  if (voting) {
    const Vocabulary vocabulary = Vocabulary::deserialize(c.vocabulary, /*borrow=*/true);
    parallelFor(
        int64_t(n),
        [&](int64_t begin, int64_t end) {
          for (int64_t i = begin; i < end; ++i) {
            const ReferenceEntry& e = c.references[size_t(i)];
            if (e.signatures.size() != e.keypoints.size() && !e.keypoints.empty())
              computed[size_t(i)] = vocabulary.signatures(descs[size_t(i)], e.words);
          }
        },
        1);
  }
  ByteWriter signature_version;  // which definition of the signatures the file holds
  signature_version.put(Vocabulary::kSignatureVersion);
  signature_version.put(uint32_t(kSignatureBits));
  auto signatureBytes = [&](size_t i) {
    const std::vector<uint64_t>& s = computed[i].empty() ? c.references[i].signatures : computed[i];
    return std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(s.data()), s.size() * sizeof(uint64_t));
  };
  const std::span<const uint8_t> fisher_bytes(reinterpret_cast<const uint8_t*>(c.fisher.data()),
                                              size_t(c.fisher.size()) * sizeof(float));
  // The feature sections stream from the entries (a 10k index holds ~1.3 GB of descriptors:
  // no second copy in memory); their checksums are computed in a first pass.
  auto keypointBytes = [&](size_t i) {
    return std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(c.references[i].keypoints.data()),
                                    c.references[i].keypoints.size() * sizeof(Keypoint));
  };
  auto descBytes = [&](size_t i) { return std::span<const uint8_t>(descs[i].data, descs[i].total()); };
  auto wordBytes = [&](size_t i) {
    return std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(c.references[i].words.data()),
                                    c.references[i].words.size() * sizeof(uint32_t));
  };
  // A section: in memory (`body`), or streamed per reference (`piece`).
  struct Pending {
    const char* name;
    std::span<const uint8_t> body;
    std::function<std::span<const uint8_t>(size_t)> piece;
    uint64_t length = 0, checksum = 0, offset = 0;
  };
  std::vector<Pending> table = {{"encoding", encoding, {}},    {"refs", refs.out, {}},
                                {"fisher", fisher_bytes, {}},  {"lsh", c.lsh, {}},
                                {"keypts", {}, keypointBytes}, {"descs", {}, descBytes}};
  ByteWriter views;
  if (c.tilt_views < 0 || c.tilt_views > 1024)
    throw std::invalid_argument("writeIndex: implausible tilt_views");
  if (c.tilt_views > 0) {
    views.put(uint32_t(1));
    views.put(uint32_t(c.tilt_views));
    table.push_back({"views", views.out, {}});
  }
  if (voting) {
    table.push_back({"vocab", c.vocabulary, {}});
    table.push_back({"words", {}, wordBytes});
    table.push_back({"invfile", c.inverted, {}});
    table.push_back({"sigs", {}, signatureBytes});
    table.push_back({"sigver", signature_version.out, {}});
  }
  uint64_t offset = alignUp(kHeaderBytes + table.size() * kTableEntryBytes);
  for (Pending& p : table) {
    if (p.piece) {
      Checksum sum;
      for (size_t i = 0; i < n; ++i) {
        const std::span<const uint8_t> piece = p.piece(i);
        sum.add(piece);
        p.length += piece.size();
      }
      p.checksum = sum.finish();
    } else {
      p.length = p.body.size();
      p.checksum = checksum64(p.body);
    }
    p.offset = offset;
    offset = alignUp(offset + p.length);
  }

  ByteWriter head;
  for (char ch : kMagic) head.put(ch);
  head.put(kFormatVersion);
  head.put(uint32_t(table.size()));
  ByteWriter entries;
  for (const Pending& p : table) {
    char name[8] = {};
    std::memcpy(name, p.name, std::min<size_t>(8, std::strlen(p.name)));
    for (char ch : name) entries.put(ch);
    entries.put(p.offset);
    entries.put(p.length);
    entries.put(p.checksum);
  }
  head.put(checksum64(entries.out));
  // The generation: a journal names the file it extends by it (and the table checksum), so a
  // rewrite of the same content still leaves the old journal behind.
  std::random_device entropy;
  head.put((uint64_t(entropy()) << 32) ^ uint64_t(entropy()) ^ uint64_t(::getpid()));
  head.out.resize(kHeaderBytes, 0);

  namespace fs = std::filesystem;
  const fs::path target(path);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::string temp_name = ".";  // built by appends: GCC 12 warns falsely on "x" + std::string
  temp_name.append(target.filename().string()).append(".tmp.").append(std::to_string(::getpid()));
  const std::string temp = (dir / temp_name).string();
  try {
    Output out(temp, options);
    out.write(head.out.data(), head.out.size());
    out.write(entries.out.data(), entries.out.size());
    for (const Pending& p : table) {
      out.padTo(p.offset);
      if (p.piece) {
        for (size_t i = 0; i < n; ++i) out.write(p.piece(i).data(), p.piece(i).size());
      } else {
        out.write(p.body.data(), p.body.size());
      }
    }
    out.syncAndClose();
    fs::rename(temp, target);  // atomic on POSIX: readers see the old file or the new one
  } catch (...) {
    std::error_code ignored;
    fs::remove(temp, ignored);
    throw;
  }
  syncDirectory(dir);  // the rename itself durable
  // The new file holds what the journal held (every rewrite starts from IndexFile::load), and
  // its generation is new: the journal is stale either way.
  std::error_code ignored;
  fs::remove(journalPath(path), ignored);
}

// --- reading -------------------------------------------------------------------------------

namespace {
FileStamp stampOf(const struct stat& st) {
  return {uint64_t(st.st_dev), uint64_t(st.st_ino), uint64_t(st.st_size),
          int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec};
}
}  // namespace

std::optional<IndexStamp> indexStamp(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  IndexStamp out{stampOf(st), std::nullopt};
  if (::stat(journalPath(path).c_str(), &st) == 0) out.journal = stampOf(st);
  return out;
}

std::string journalPath(const std::string& index_path) { return index_path + ".adds"; }

struct IndexFile::Journal {
  std::vector<std::vector<Keypoint>> keypoints;
  std::vector<cv::Mat> descriptors;  // CV_8U
  std::vector<std::vector<uint32_t>> words;
  std::vector<std::vector<uint64_t>> signatures;  // empty where the file has none
  RowMatrixF fisher;              // every reference's: the file's rows, then the journal's
  std::vector<uint8_t> lsh;       // the file's tables with the journal's rows appended
  std::vector<uint8_t> inverted;  // over every reference's words
};

struct IndexFile::Mapping {
  const uint8_t* data = nullptr;
  uint64_t size = 0;
  ~Mapping() {
    if (data) ::munmap(const_cast<uint8_t*>(data), size);
  }
};

IndexFile IndexFile::open(const std::string& path, bool verify_checksums, bool voting_sections) {
  IndexFile f;
  f.path_ = path;
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(sysError("cannot open index " + path));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    throw std::runtime_error(sysError("cannot stat " + path));
  }
  f.stamp_.file = stampOf(st);
  auto map = std::make_shared<Mapping>();
  map->size = uint64_t(st.st_size);
  if (map->size < kHeaderBytes) {
    ::close(fd);
    throw std::runtime_error(path + ": not a Jaguar index (" + std::to_string(map->size) +
                             " bytes, truncated?)");
  }
  void* p = ::mmap(nullptr, map->size, PROT_READ, MAP_SHARED, fd, 0);
  ::close(fd);
  if (p == MAP_FAILED) throw std::runtime_error(sysError("cannot map " + path));
  map->data = static_cast<const uint8_t*>(p);
  f.map_ = map;

  const std::span<const uint8_t> all(map->data, map->size);
  Parser head(all.first(kHeaderBytes), path + ", header");
  for (char ch : kMagic)
    if (head.get<char>() != ch) head.fail("bad magic: not a Jaguar index file");
  const auto version = head.get<uint32_t>();
  if (version != kFormatVersion)
    head.fail("format version " + std::to_string(version) + "; this build reads version " +
              std::to_string(kFormatVersion) + " (rebuild the index with this jaguar-index)");
  const auto count = head.get<uint32_t>();
  const auto table_sum = head.get<uint64_t>();
  f.table_checksum_ = table_sum;
  f.generation_ = head.get<uint64_t>();  // 0 in files written before generations
  if (count < 1 || count > 64) head.fail(std::to_string(count) + " sections is not plausible");
  if (kHeaderBytes + count * kTableEntryBytes > map->size) head.fail("the section table is truncated");
  const auto table_bytes = all.subspan(kHeaderBytes, count * kTableEntryBytes);
  if (checksum64(table_bytes) != table_sum) head.fail("the section table is corrupted (checksum mismatch)");
  Parser table(table_bytes, path + ", section table");
  for (uint32_t s = 0; s < count; ++s) {
    char name[9] = {};
    for (int i = 0; i < 8; ++i) name[i] = table.get<char>();
    SectionInfo info{name, table.get<uint64_t>(), table.get<uint64_t>(), table.get<uint64_t>()};
    if (info.offset > map->size || info.length > map->size - info.offset)
      throw std::runtime_error(path + ", section " + info.name + ": extends past the end of the file (" +
                               std::to_string(map->size) + " bytes): truncated");
    f.sections_.push_back(info);
  }
  for (const char* required : kSectionNames)
    if (std::none_of(f.sections_.begin(), f.sections_.end(),
                     [&](const SectionInfo& s) { return s.name == required; }))
      throw std::runtime_error(path + ": section " + std::string(required) + " is missing");
  f.checkSections(verify_checksums);

  try {
    f.model_ = EncodingModel::deserialize(f.section("encoding"));
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ", section encoding: " + e.what());
  }
  Parser refs(f.section("refs"), path + ", section refs");
  const auto n = refs.get<uint64_t>();
  if (n > refs.bytes.size()) refs.fail("claims " + std::to_string(n) + " references");
  f.first_feature_.push_back(0);
  for (uint64_t i = 0; i < n; ++i) {
    ReferenceInfo r;
    r.id = refs.getString();
    r.name = refs.getString();
    r.width = refs.get<int32_t>();
    r.height = refs.get<int32_t>();
    const auto first = refs.get<uint64_t>(), features = refs.get<uint64_t>();
    r.searchable = (refs.get<uint32_t>() & kFlagSearchable) != 0;
    r.metadata = refs.getString();
    if (!f.rows_.emplace(r.id, size_t(i)).second) refs.fail("reference id " + r.id + " occurs twice");
    if (first != f.first_feature_.back()) refs.fail("reference " + r.id + ": features out of order");
    f.first_feature_.push_back(first + features);
    f.references_.push_back(std::move(r));
  }
  if (refs.at != refs.bytes.size()) refs.fail("unexpected trailing bytes");
  const uint64_t features = f.first_feature_.back();
  auto expect = [&](const char* name, uint64_t bytes) {
    if (f.section(name).size() != bytes)
      throw std::runtime_error(path + ", section " + name + ": " + std::to_string(f.section(name).size()) +
                               " bytes where " + std::to_string(n) + " references need " +
                               std::to_string(bytes));
  };
  expect("fisher", n * uint64_t(f.model_.fisherDims()) * sizeof(float));
  expect("keypts", features * sizeof(Keypoint));
  expect("descs", features * 128);
  f.keypts_ = reinterpret_cast<const Keypoint*>(f.section("keypts").data());
  f.descs_ = f.section("descs").data();
  const auto has = [&](const char* name) {
    return std::any_of(f.sections_.begin(), f.sections_.end(),
                       [&](const SectionInfo& s) { return s.name == name; });
  };
  if (has("views")) {
    Parser views(f.section("views"), path + ", section views");
    const auto version = views.get<uint32_t>(), count = views.get<uint32_t>();
    if (version != 1 || count > 1024 || views.at != views.bytes.size()) views.fail("not a views record");
    f.tilt_views_ = int(count);
  }
  const int voting = has("vocab") + has("words") + has("invfile");
  if (voting != 0 && voting != 3)
    throw std::runtime_error(path + ": sections vocab, words and invfile come together; some are missing");
  if (voting == 3 && voting_sections) {
    expect("words", features * sizeof(uint32_t));
    f.words_ = reinterpret_cast<const uint32_t*>(f.section("words").data());
    if (has("sigs") && has("sigver")) {
      Parser version(f.section("sigver"), path + ", section sigver");
      const auto which = version.get<uint32_t>(), bits = version.get<uint32_t>();
      // Signatures of another definition are not read (jaguar-index compact makes them again).
      if (which == Vocabulary::kSignatureVersion && bits == uint32_t(kSignatureBits) &&
          version.at == version.bytes.size()) {
        expect("sigs", features * sizeof(uint64_t));
        f.signatures_ = reinterpret_cast<const uint64_t*>(f.section("sigs").data());
      }
    }
    try {
      f.vocabulary_ =
          std::make_shared<const Vocabulary>(Vocabulary::deserialize(f.section("vocab"), /*borrow=*/true));
      f.inverted_ = std::make_shared<const InvertedFile>(InvertedFile::borrow(f.section("invfile")));
    } catch (const std::exception& e) {
      throw std::runtime_error(path + ": " + e.what());
    }
    if (f.inverted_->rows() != n || f.inverted_->words() != f.vocabulary_->words())
      throw std::runtime_error(path + ", section invfile: built for " + std::to_string(f.inverted_->rows()) +
                               " references of a " + std::to_string(f.inverted_->words()) +
                               "-word vocabulary; the index has " + std::to_string(n) + " and " +
                               std::to_string(f.vocabulary_->words()));
  }
  f.base_references_ = f.references_.size();
  f.readJournal();
  return f;
}

void IndexFile::readJournal() {
  const std::string path = journalPath(path_);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return;
    throw std::runtime_error(sysError("cannot open the journal " + path));
  }
  struct stat st {};
  std::vector<uint8_t> bytes;
  bool read_ok = ::fstat(fd, &st) == 0;
  if (read_ok) {
    stamp_.journal = stampOf(st);
    bytes.resize(size_t(st.st_size));
    for (size_t at = 0; read_ok && at < bytes.size();) {
      const ssize_t got = ::pread(fd, bytes.data() + at, bytes.size() - at, off_t(at));
      read_ok = got > 0;
      at += got > 0 ? size_t(got) : 0;
    }
  }
  ::close(fd);
  if (!read_ok) throw std::runtime_error(sysError("cannot read the journal " + path));
  // A header cut short is a first append that never finished: it added nothing.
  if (bytes.size() < kJournalHeaderBytes) return;
  Parser head(std::span<const uint8_t>(bytes).first(kJournalHeaderBytes), path + ", header");
  for (char ch : kJournalMagic)
    if (head.get<char>() != ch) head.fail("not a Jaguar index journal");
  if (head.get<uint32_t>() != kJournalVersion) head.fail("a journal of another version");
  head.get<uint32_t>();
  const auto table = head.get<uint64_t>(), generation = head.get<uint64_t>();
  if (table != table_checksum_ || generation != generation_) {
    journal_stale_ = true;
    journal_problem_ = path + " extends another version of " + path_ +
                       " (a restored copy, or a crash after a rewrite): its " + std::to_string(bytes.size()) +
                       " bytes are not served; the next add moves it to " + path + ".stale";
    return;
  }

  auto j = std::make_shared<Journal>();
  const int dims = model_.fisherDims();
  std::vector<float> fisher_rows;
  uint64_t at = kJournalHeaderBytes;
  for (int record = 1; bytes.size() - at >= kRecordHeaderBytes; ++record) {
    Parser frame(std::span<const uint8_t>(bytes).subspan(at, kRecordHeaderBytes), path);
    const auto length = frame.get<uint64_t>(), sum = frame.get<uint64_t>();
    if (length > bytes.size() - at - kRecordHeaderBytes) break;  // an append cut short: never acknowledged
    const auto payload = std::span<const uint8_t>(bytes).subspan(at + kRecordHeaderBytes, length);
    const bool last = at + kRecordHeaderBytes + length == bytes.size();
    if (checksum64(payload) != sum) {
      if (last) break;  // the last append, torn
      throw std::runtime_error(path + ", record " + std::to_string(record) +
                               ": corrupted (checksum mismatch); to serve the index without the "
                               "references added online, move the journal aside");
    }
    Parser p(payload, path + ", record " + std::to_string(record));
    ReferenceInfo r;
    r.id = p.getString();
    r.name = p.getString();
    r.metadata = p.getString();
    r.width = p.get<int32_t>();
    r.height = p.get<int32_t>();
    r.searchable = (p.get<uint32_t>() & kFlagSearchable) != 0;
    const auto n = p.get<uint64_t>();
    std::vector<Keypoint> keypoints = p.getArray<Keypoint>(n);
    std::vector<uint8_t> descriptor_bytes = p.getArray<uint8_t>(n * 128);
    const auto word_count = p.get<uint64_t>();
    if (word_count != 0 && word_count != n) p.fail("words for some keypoints only");
    if (vocabulary_ && r.searchable && word_count == 0) p.fail("no words, and the index has a vocabulary");
    std::vector<uint32_t> words = p.getArray<uint32_t>(word_count);
    if (p.get<uint32_t>() != uint32_t(dims)) p.fail("a Fisher vector of another size");
    const std::vector<float> fisher = p.getArray<float>(uint64_t(dims));
    std::vector<uint64_t> signatures;
    if (p.at != payload.size()) {
      const auto signature_count = p.get<uint64_t>();
      if (signature_count != word_count) p.fail("signatures for some keypoints only");
      signatures = p.getArray<uint64_t>(signature_count);
    }
    if (p.at != payload.size()) p.fail("unexpected trailing bytes");
    if (!rows_.emplace(r.id, references_.size()).second)
      p.fail("adds reference " + r.id + ", which the index holds already");
    fisher_rows.insert(fisher_rows.end(), fisher.begin(), fisher.end());
    cv::Mat descriptors = cv::Mat(int(n), 128, CV_8U, descriptor_bytes.data()).clone();
    references_.push_back(std::move(r));
    j->keypoints.push_back(std::move(keypoints));
    j->descriptors.push_back(std::move(descriptors));
    j->words.push_back(std::move(words));
    j->signatures.push_back(std::move(signatures));
    at += kRecordHeaderBytes + length;
  }
  journal_bytes_ = at;
  if (at < bytes.size())
    journal_problem_ = "the last " + std::to_string(bytes.size() - at) + " bytes of " + path +
                       " are an add cut short (a crash before it was answered): not served; the next add "
                       "drops them";
  if (references_.size() == base_references_) return;

  // The sections over every reference, rebuilt in memory with the journal's rows.
  const int64_t base = int64_t(base_references_), total = int64_t(references_.size());
  j->fisher.resize(total, dims);
  if (base > 0)
    j->fisher.topRows(base) =
        Eigen::Map<const RowMatrixF>(reinterpret_cast<const float*>(section("fisher").data()), base, dims);
  j->fisher.bottomRows(total - base) = Eigen::Map<const RowMatrixF>(fisher_rows.data(), total - base, dims);
  LshIndex lsh = LshIndex::borrow(section("lsh"), {j->fisher.data(), base, dims});
  lsh.append({j->fisher.data(), total, dims});
  j->lsh = lsh.serialize();
  journal_ = j;
  if (vocabulary_) {
    std::vector<std::span<const uint32_t>> rows;
    for (size_t i = 0; i < references_.size(); ++i)
      rows.push_back(references_[i].searchable ? words(i) : std::span<const uint32_t>{});
    // Records of a version before the signatures: theirs computed, as writeIndex would store them.
    for (size_t i = 0; i < j->descriptors.size(); ++i)
      if (signatures_ && j->signatures[i].size() != j->words[i].size())
        j->signatures[i] = vocabulary_->signatures(j->descriptors[i], j->words[i]);
    try {
      j->inverted = InvertedFile::extend(InvertedFile::borrow(section("invfile")), rows);
    } catch (const std::exception& e) {
      throw std::runtime_error(path + ": " + e.what());
    }
    inverted_ = std::make_shared<const InvertedFile>(InvertedFile::borrow(j->inverted));
  }
}

IndexFile IndexFile::refreshed() const {
  const std::optional<IndexStamp> now = indexStamp(path_);
  if (!now || !(now->file == stamp_.file)) return open(path_, /*verify_checksums=*/false);
  IndexFile f = *this;  // the mapping, the vocabulary and the file's references shared
  for (size_t i = base_references_; i < f.references_.size(); ++i) f.rows_.erase(f.references_[i].id);
  f.references_.resize(base_references_);
  f.journal_.reset();
  f.journal_bytes_ = 0;
  f.journal_problem_.clear();
  f.journal_stale_ = false;
  f.stamp_.journal.reset();
  if (f.vocabulary_)
    f.inverted_ = std::make_shared<const InvertedFile>(InvertedFile::borrow(f.section("invfile")));
  f.readJournal();
  return f;
}

void appendJournal(const IndexFile& index, const std::vector<ReferenceEntry>& entries,
                   const RowMatrixF& fisher) {
  const std::string path = journalPath(index.path());
  const std::optional<IndexStamp> now = indexStamp(index.path());
  if (!now || !(*now == index.stamp()))
    throw std::runtime_error(index.path() + " changed since it was opened; open it again before adding");
  const int dims = index.model().fisherDims();
  if (size_t(fisher.rows()) != entries.size() || (fisher.rows() > 0 && fisher.cols() != dims))
    throw std::invalid_argument("appendJournal: " + std::to_string(fisher.rows()) + " Fisher vectors for " +
                                std::to_string(entries.size()) + " references");
  ByteWriter records;
  std::vector<std::string> ids;
  for (size_t i = 0; i < entries.size(); ++i) {
    const ReferenceEntry& e = entries[i];
    if (index.find(e.info.id) >= 0 || std::find(ids.begin(), ids.end(), e.info.id) != ids.end())
      throw std::invalid_argument("appendJournal: duplicate reference id \"" + e.info.id + "\"");
    ids.push_back(e.info.id);
    requireMetadataSize(e.info);
    if (index.vocabulary() && e.info.searchable && e.words.size() != e.keypoints.size())
      throw std::invalid_argument("reference " + e.info.id + ": " + std::to_string(e.words.size()) +
                                  " words for " + std::to_string(e.keypoints.size()) + " keypoints");
    const cv::Mat descs = descriptorBytes(e);
    ByteWriter r;
    r.putString(e.info.id);
    r.putString(e.info.name);
    r.putString(e.info.metadata);
    r.put(int32_t(e.info.width));
    r.put(int32_t(e.info.height));
    r.put(uint32_t(e.info.searchable ? kFlagSearchable : 0));
    r.put(uint64_t(e.keypoints.size()));
    r.putArray(e.keypoints.data(), e.keypoints.size());
    r.putArray(descs.data, descs.total());
    const bool words = index.vocabulary() && e.words.size() == e.keypoints.size() && !e.keypoints.empty();
    r.put(uint64_t(words ? e.words.size() : 0));
    if (words) r.putArray(e.words.data(), e.words.size());
    r.put(uint32_t(dims));
    r.putArray(fisher.row(Eigen::Index(i)).data(), size_t(dims));
    // Last, where the words have them: the signatures (a record without is read as of a
    // version before them, and its signatures computed).
    if (words && e.signatures.size() == e.words.size()) {
      r.put(uint64_t(e.signatures.size()));
      r.putArray(e.signatures.data(), e.signatures.size());
    }
    records.put(uint64_t(r.out.size()));
    records.put(checksum64(r.out));
    records.putArray(r.out.data(), r.out.size());
  }

  // A journal of another version of the file is kept aside, not overwritten: its references
  // may be in no other copy.
  if (index.journal_stale_ && ::rename(path.c_str(), (path + ".stale").c_str()) != 0)
    throw std::runtime_error(sysError("cannot move the stale journal " + path + " aside"));
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(sysError("cannot open the journal " + path));
  auto fail = [&](const std::string& what) {
    const std::string message = sysError(what + " " + path);
    ::close(fd);
    throw std::runtime_error(message);
  };
  auto writeAt = [&](const std::vector<uint8_t>& bytes, uint64_t at) {
    for (size_t done = 0; done < bytes.size();) {
      const ssize_t n = ::pwrite(fd, bytes.data() + done, bytes.size() - done, off_t(at + done));
      if (n <= 0) fail("cannot write the journal");
      done += size_t(n);
    }
  };
  uint64_t at = index.journalBytes();
  if (at == 0) {
    // None of this file's yet (none, a stale one, a torn first header): a new header, on disk
    // before any record.
    ByteWriter head;
    for (char ch : kJournalMagic) head.put(ch);
    head.put(kJournalVersion);
    head.put(uint32_t(0));
    head.put(index.table_checksum_);
    head.put(index.generation_);
    if (::ftruncate(fd, 0) != 0) fail("cannot truncate the journal");
    writeAt(head.out, 0);
    if (::fsync(fd) != 0) fail("cannot flush the journal");
    const std::filesystem::path p(path);
    syncDirectory(p.has_parent_path() ? p.parent_path() : std::filesystem::path("."));
    at = kJournalHeaderBytes;
  }
  writeAt(records.out, at);
  // Past the new end: a torn append of before, which no reader counted.
  if (::ftruncate(fd, off_t(at + records.out.size())) != 0) fail("cannot truncate the journal");
  if (::fsync(fd) != 0) fail("cannot flush the journal");
  ::close(fd);
}

void IndexFile::verify() const { checkSections(true); }

void IndexFile::checkSections(bool large_too) const {
  const std::span<const uint8_t> all(map_->data, map_->size);
  for (const SectionInfo& s : sections_) {
    const bool small = s.name == "encoding" || s.name == "refs";
    if ((small || large_too) && checksum64(all.subspan(s.offset, s.length)) != s.checksum)
      throw std::runtime_error(path_ + ", section " + s.name + ": corrupted (checksum mismatch)");
    if (!small && large_too) {
      // The pages read for the checksum leave this process's memory (they stay in the page
      // cache): its resident set is then what recognition reads, not the whole file.
      const uint64_t page = uint64_t(::sysconf(_SC_PAGESIZE));
      const uint64_t first = (s.offset + page - 1) / page * page, end = (s.offset + s.length) / page * page;
      if (end > first) ::madvise(const_cast<uint8_t*>(map_->data) + first, end - first, MADV_DONTNEED);
    }
  }
}

uint32_t IndexFile::formatVersion() const { return kFormatVersion; }
uint64_t IndexFile::fileSize() const { return map_->size; }

std::span<const uint8_t> IndexFile::section(const std::string& name) const {
  for (const SectionInfo& s : sections_)
    if (s.name == name) return {map_->data + s.offset, s.length};
  throw std::logic_error("IndexFile: no section " + name);
}

int64_t IndexFile::find(const std::string& id) const {
  const auto it = rows_.find(id);
  return it == rows_.end() ? -1 : int64_t(it->second);
}

VectorSet IndexFile::fisherVectors() const {
  if (journal_) return {journal_->fisher.data(), int64_t(size()), model_.fisherDims()};
  return {reinterpret_cast<const float*>(section("fisher").data()), int64_t(size()), model_.fisherDims()};
}

std::span<const uint8_t> IndexFile::lshBytes() const { return journal_ ? journal_->lsh : section("lsh"); }

std::span<const Keypoint> IndexFile::keypoints(size_t i) const {
  if (i >= base_references_) return journal_->keypoints.at(i - base_references_);
  return {keypts_ + first_feature_.at(i), keypts_ + first_feature_.at(i + 1)};
}

std::span<const uint32_t> IndexFile::words(size_t i) const {
  if (!vocabulary_) return {};
  if (i >= base_references_) return journal_->words.at(i - base_references_);
  return {words_ + first_feature_.at(i), words_ + first_feature_.at(i + 1)};
}

std::span<const uint64_t> IndexFile::signatures(size_t i) const {
  if (!vocabulary_ || !signatures_) return {};
  if (i >= base_references_) return journal_->signatures.at(i - base_references_);
  return {signatures_ + first_feature_.at(i), signatures_ + first_feature_.at(i + 1)};
}

cv::Mat IndexFile::descriptors(size_t i) const {
  if (i >= base_references_) return journal_->descriptors.at(i - base_references_);
  const uint64_t a = first_feature_.at(i), b = first_feature_.at(i + 1);
  return cv::Mat(int(b - a), 128, CV_8U, const_cast<uint8_t*>(descs_ + a * 128));
}

IndexContents IndexFile::load(Descriptors descriptors_as) const {
  IndexContents c;
  c.model = model_;
  c.tilt_views = tilt_views_;
  const VectorSet v = fisherVectors();
  c.fisher = Eigen::Map<const RowMatrixF>(v.data, v.rows, v.dims);
  const auto lsh = lshBytes();
  c.lsh.assign(lsh.begin(), lsh.end());
  if (vocabulary_) {
    const auto v = section("vocab");
    const auto inv = journal_ ? std::span<const uint8_t>(journal_->inverted) : section("invfile");
    c.vocabulary.assign(v.begin(), v.end());
    c.inverted.assign(inv.begin(), inv.end());
  }
  for (size_t i = 0; i < size(); ++i) {
    const auto k = keypoints(i);
    const auto w = words(i);
    const auto g = signatures(i);
    c.references.push_back({references_[i], std::vector<Keypoint>(k.begin(), k.end()),
                            descriptors_as == Descriptors::Copied ? descriptors(i).clone() : descriptors(i),
                            std::vector<uint32_t>(w.begin(), w.end()),
                            std::vector<uint64_t>(g.begin(), g.end())});
  }
  return c;
}

}  // namespace jaguar
