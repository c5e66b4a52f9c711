// The reference index file: everything online recognition needs, in one file that is
// memory-mapped (fast start, one copy in memory for every server process on the machine).
//
// Layout (little-endian): a 64-byte header (magic "JAGUARIX", format version, section count,
// checksum of the section table), the section table (per section: an 8-byte name, offset,
// length, checksum), then the sections, each 64-byte aligned:
//   encoding  EncodingModel::serialize(): feature settings, PCA, GMM
//   refs      per reference: id, name, width, height, its slice of the feature arrays, flags,
//             metadata (format version 2)
//   fisher    references x fisherDims float32 Fisher vectors (row r = reference r)
//   lsh       the LSH index's tables (pipeline/lsh.hpp)
//   keypts    every reference's keypoints (pipeline Keypoint records), one after another
//   descs     their descriptors as uint8, 128 per keypoint
// and, when the index has a visual vocabulary (descriptor-level voting, pipeline/vocabulary.hpp):
//   vocab     Vocabulary::serialize()
//   words     every keypoint's word, uint32, in the keypts order
//   invfile   InvertedFile::build() over those words
//   sigs      every keypoint's Hamming signature in its word (Vocabulary::signatures), uint64,
//             in the keypts order, and `sigver` (uint32 Vocabulary::kSignatureVersion, uint32
//             bits); absent in older files, whose votes check the descriptors (and signatures
//             of another version are not read)
// and, when the references hold features of tilted views, `views` (uint32 version, uint32 views).
// Readers look sections up by name, so the optional ones need no new format version.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "pipeline/encoding.hpp"
#include "pipeline/features.hpp"
#include "retrieval/references.hpp"
#include "retrieval/search.hpp"

namespace jaguar {

/// One reference's data for writing.
struct ReferenceEntry {
  ReferenceInfo info;
  std::vector<Keypoint> keypoints;
  cv::Mat descriptors;  ///< CV_8U (or CV_32F with integer values 0..255), keypoints x 128
  /// The vocabulary word of each keypoint, when the index has a vocabulary; else empty.
  std::vector<uint32_t> words;
  /// Their Hamming signatures (Vocabulary::signatures); writeIndex computes those missing.
  std::vector<uint64_t> signatures;
};

/// The whole content of an index, in memory: what the builder writes.
struct IndexContents {
  EncodingModel model;
  std::vector<ReferenceEntry> references;
  RowMatrixF fisher;         ///< references x model.fisherDims()
  std::vector<uint8_t> lsh;  ///< the LSH tables, serialised
  /// Optional (both empty: none): Vocabulary::serialize() and InvertedFile::build() over the
  /// references' words (index_builder/builder.hpp: buildVocabulary).
  std::vector<uint8_t> vocabulary, inverted;
  /// Tilted views whose features each reference also holds (index_builder/builder.hpp:
  /// makeReferenceEntry); additions must be extracted the same way. Section `views` when > 0.
  int tilt_views = 0;
};

struct SectionInfo {
  std::string name;
  uint64_t offset = 0, length = 0, checksum = 0;
};

struct IndexWriteOptions {
  /// For tests: throw std::runtime_error after writing this many bytes (0: never), as a full
  /// disk or a crash would interrupt the write.
  uint64_t fail_after_bytes = 0;
};

/// Writes `contents` to `path` atomically: into a temporary file beside it, flushed to disk,
/// then renamed over `path`. Whatever interrupts the write, `path` keeps its old content (and
/// the temporary file is removed when the interruption is an exception).
void writeIndex(const std::string& path, const IndexContents& contents,
                const IndexWriteOptions& options = {});

/// A 64-bit checksum of bytes (8 at a time; not cryptographic: it catches corruption).
uint64_t checksum64(std::span<const uint8_t> bytes);

/// Which file a path names, and which version of it: a rewrite (writeIndex renames a new file
/// over the path) changes the inode, an in-place change or an append the size or modification
/// time.
struct FileStamp {
  uint64_t device = 0, inode = 0, size = 0;
  int64_t modified_ns = 0;
  bool operator==(const FileStamp&) const = default;
};
/// An index's version: its file's stamp and its journal's (none without one).
struct IndexStamp {
  FileStamp file;
  std::optional<FileStamp> journal;
  bool operator==(const IndexStamp&) const = default;
};
/// The stamp of the index at `path` now; nullopt when its file cannot be stat'ed (being
/// replaced, removed).
std::optional<IndexStamp> indexStamp(const std::string& path);

/// The journal beside an index file: `<path>.adds`, the references added online (appendJournal)
/// since the file was last written. IndexFile::open serves the file and its journal as one
/// index; writeIndex folds it in (every rewrite starts from IndexFile::load, which includes
/// them) and removes it. A journal records which file it extends (the file's table checksum
/// and the random generation writeIndex gives every file), so one left beside a newer file,
/// as a crash between the rename and the removal would leave it, is ignored.
std::string journalPath(const std::string& index_path);

class IndexFile;
/// Appends references to the journal of `index` (which must be the file and journal as they
/// are now: throws std::runtime_error otherwise) and flushes it to disk: an add in the time of
/// its own bytes, whatever the index's size. `entries` carry their words (where the index has
/// a vocabulary), `fisher` their Fisher vectors, a row each. The caller holds the IndexLock.
/// IndexFile::open of the path then serves them.
void appendJournal(const IndexFile& index, const std::vector<ReferenceEntry>& entries,
                   const RowMatrixF& fisher);

/// A read-only, memory-mapped index. Views (vectors, keypoints, descriptors) borrow the mapping
/// and stay valid while any copy of this IndexFile lives.
class IndexFile : public ReferenceDatabase {
 public:
  /// Maps and checks the file: magic, version, the section table, every section's bounds and
  /// checksum (verify_checksums = false skips the large sections' checksums for a faster
  /// start), and the consistency of counts between sections. Throws std::runtime_error naming
  /// the file, the section and the problem.
  /// `voting` false ignores the vocabulary sections (jaguar-index vocab replaces them, even when
  /// they are of an older format or damaged).
  static IndexFile open(const std::string& path, bool verify_checksums = true, bool voting = true);

  /// This index with its journal read again (after appendJournal), the file's mapping, sections
  /// and vocabulary shared rather than read anew: open() of the path in a fraction of its time.
  /// A file replaced meanwhile is opened anew.
  IndexFile refreshed() const;

  /// Recomputes every section's checksum; throws as open() does on a mismatch.
  void verify() const;

  const std::string& path() const { return path_; }
  /// The stamp of the file and journal this was opened from (indexStamp() of path() differs once
  /// another file has replaced it or references were appended).
  const IndexStamp& stamp() const { return stamp_; }
  /// References of the journal (the last journalReferences() rows) and its valid bytes.
  size_t journalReferences() const { return references_.size() - base_references_; }
  uint64_t journalBytes() const { return journal_bytes_; }
  /// What of the journal is not served, for a warning (empty: nothing): one of another version
  /// of the file (a restored backup, a crash between a rewrite's rename and the journal's
  /// removal), or a last append cut short (a crash before it was answered).
  const std::string& journalProblem() const { return journal_problem_; }
  uint32_t formatVersion() const;
  uint64_t fileSize() const;
  const std::vector<SectionInfo>& sections() const { return sections_; }

  const EncodingModel& model() const override { return model_; }
  size_t size() const override { return references_.size(); }
  const ReferenceInfo& reference(size_t i) const override { return references_.at(i); }
  /// Row of the reference with this id, or -1 (a hash lookup).
  int64_t find(const std::string& id) const;

  /// The Fisher vectors, row r = reference r (borrowed from the mapping).
  VectorSet fisherVectors() const override;
  std::span<const uint8_t> lshBytes() const override;
  std::span<const Keypoint> keypoints(size_t i) const override;
  /// keypoints(i).size() x 128, CV_8U, a header over the mapping (no copy).
  cv::Mat descriptors(size_t i) const override;
  enum class Descriptors {
    Copied,    ///< the contents stand alone
    Borrowed,  ///< descriptor matrices are headers over the mapping (no copy of the largest
               ///< section): the contents need this IndexFile (or a copy of it) alive
  };
  /// Everything read out, for rewriting the index (jaguar-index add/remove, the server's
  /// updates). Rewriting the file while it is mapped is safe: writeIndex renames a new file
  /// over it, and the mapping keeps the old one.
  IndexContents load(Descriptors descriptors = Descriptors::Copied) const;

  /// Tilted views per reference (IndexContents::tilt_views; 0 without the section).
  int tiltViews() const { return tilt_views_; }
  const Vocabulary* vocabulary() const override { return vocabulary_.get(); }
  const InvertedFile* invertedFile() const override { return inverted_.get(); }
  /// The words of reference i's keypoints (empty without a vocabulary).
  std::span<const uint32_t> words(size_t i) const;
  /// Their Hamming signatures (empty without a vocabulary, or in a file older than them).
  std::span<const uint64_t> signatures(size_t i) const override;
  /// Whether the file has a vocabulary without the signatures, or with those of another
  /// definition (written by another version): jaguar-index compact makes them.
  bool lacksSignatures() const { return vocabulary_ && !signatures_; }

 private:
  struct Mapping;
  std::span<const uint8_t> section(const std::string& name) const;
  /// Throws naming the first section whose checksum fails: the small ones always, the large
  /// ones when `large_too`.
  void checkSections(bool large_too) const;

  std::shared_ptr<const Mapping> map_;
  std::string path_;
  IndexStamp stamp_;
  uint64_t table_checksum_ = 0, generation_ = 0;  // what a journal of this file records
  /// The journal's references (rows base_references_ on), held in memory; with them, the
  /// sections that span every reference are rebuilt in memory (fisher, lsh, invfile).
  struct Journal;
  void readJournal();
  std::shared_ptr<const Journal> journal_;
  size_t base_references_ = 0;
  uint64_t journal_bytes_ = 0;
  std::string journal_problem_;
  bool journal_stale_ = false;
  friend void appendJournal(const IndexFile& index, const std::vector<ReferenceEntry>& entries,
                            const RowMatrixF& fisher);
  std::vector<SectionInfo> sections_;
  EncodingModel model_;
  std::vector<ReferenceInfo> references_;
  std::unordered_map<std::string, size_t> rows_;  // id -> row
  std::vector<uint64_t> first_feature_;           // references + 1 entries: slices of keypts/descs
  // The per-reference sections, found once (keypoints(), descriptors() and words() are on the
  // recognition path, once per candidate or vote).
  const Keypoint* keypts_ = nullptr;
  const uint8_t* descs_ = nullptr;
  const uint32_t* words_ = nullptr;
  const uint64_t* signatures_ = nullptr;          // null: no section sigs
  std::shared_ptr<const Vocabulary> vocabulary_;  // null: no vocabulary sections
  std::shared_ptr<const InvertedFile> inverted_;  // borrows the mapping
  int tilt_views_ = 0;
};

}  // namespace jaguar
