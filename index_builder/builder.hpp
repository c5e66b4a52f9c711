// Building and updating a reference index: listing the images, decoding (threads) overlapped
// with feature extraction, training the encoding model, Fisher vectors, LSH tables.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "index_builder/index_file.hpp"
#include "index_builder/training.hpp"
#include "retrieval/lsh.hpp"
#include "runtime/context.hpp"

namespace jaguar {

/// One image to index.
struct ImageSource {
  std::string id, name, path;
};

/// The images of a folder (searched recursively; files OpenCV can decode by extension: jpg,
/// jpeg, png, bmp, tif, tiff, webp, ppm, pgm; id = path relative to the folder without the
/// extension, '/'-separated; name = file name), in path order, or of a CSV file with the columns
/// id,name,path (UTF-8; an optional header row "id,name,path"; fields may be double-quoted;
/// paths relative to the CSV's folder). Throws std::invalid_argument for a missing source, a
/// malformed CSV line (naming it) or duplicate ids (naming them), before any image is read.
std::vector<ImageSource> listImages(const std::string& dir_or_csv);

/// Throws std::invalid_argument naming the first id of `sources` that occurs twice (there or
/// in `existing`), and the first id or name that cannot be stored (referenceIdProblem).
void requireUniqueIds(const std::vector<ImageSource>& sources, const std::vector<std::string>& existing = {});

/// Largest IndexBuildOptions::tilt_views.
constexpr int kMaxTiltViews = 8;

/// One decoded image's entry (any depth; 16-bit scaled to 8). Not searchable when it has no
/// features. Throws std::invalid_argument when the extractor refuses the image.
/// `tilt_views` > 0 adds the features of that many tilted views (affine simulation, as in
/// ASIFT): the image rotated by j x 180 / tilt_views degrees and halved along x (a tilt of 60
/// degrees), its keypoints mapped back into the image's coordinates. A photo at a steep angle
/// then finds descriptors of its own view.
ReferenceEntry makeReferenceEntry(const std::string& id, const std::string& name, const cv::Mat& image,
                                  FeatureExtractor& extractor, int tilt_views = 0);

/// Called as images finish: (done, total).
using ProgressFn = std::function<void(size_t, size_t)>;

/// The progress of a build's phases: progress(phase, unit) gives the callback that phase then
/// calls with (done, total), counted in `unit`s: ("extracting", "images"), ("training the GMM",
/// "EM iterations"), ("encoding Fisher vectors", "references"), ("training the vocabulary",
/// "descriptors"), ("quantising", "references"). Each phase ends with done == total. Empty:
/// none.
using PhaseProgress = std::function<ProgressFn(const std::string& phase, const std::string& unit)>;

/// Decodes `sources` on `decode_threads` threads (0 = all cores) while `extractor` runs on the
/// calling thread, in input order. An image that cannot be read or decoded, or that the
/// extractor refuses (too small, too large), is skipped with a line in `problems` naming it.
/// An image without features is kept, marked not searchable, with a line in `problems`.
/// Descriptors are returned as CV_8U.
std::vector<ReferenceEntry> extractReferences(const std::vector<ImageSource>& sources,
                                              FeatureExtractor& extractor, int decode_threads,
                                              const ProgressFn& progress, std::vector<std::string>& problems,
                                              int tilt_views = 0);

struct IndexBuildOptions {
  /// "vulkan" (VulkanSift and VulkanFisherEncoder) or "cpu" (OpenCV SIFT and Eigen).
  std::string backend = "vulkan";
  SiftOptions sift;
  EncodingTrainingOptions training;
  LshParams lsh;
  /// The visual vocabulary for descriptor-level voting (pipeline/vocabulary.hpp); `voting`
  /// false leaves it out (recognition then has the paper's Fisher-vector shortlist only).
  bool voting = true;
  VocabularyOptions vocabulary;
  /// Tilted views per reference (makeReferenceEntry; 0: none), kept in the index for updates.
  /// On 600 synthetic cluttered queries against 10,000 covers (voting, K = 5) 4 views raised
  /// top-1 from 83.5 / 90.1 / 90.6% to 91.9 / 96.3 / 97.8% (200x267 / 300x400 / 400x533), for
  /// 3.6x the features (25.3M), 2.8x the index file (4.7 GB) and ~7x the extraction work.
  int tilt_views = 4;
  int decode_threads = 0;
  /// Throws std::invalid_argument naming the first bad field.
  void check() const;
};

/// The device-backed or CPU parts a build or update uses, made once.
class IndexBackend {
 public:
  /// `backend` "vulkan" makes a Context (throws when there is no device); "cpu" needs none.
  IndexBackend(const std::string& backend, const SiftOptions& sift);
  ~IndexBackend();
  FeatureExtractor& extractor() { return *extractor_; }
  /// The device of the vulkan backend; null for cpu.
  Context* context() { return context_.get(); }
  std::unique_ptr<FisherEncoder> encoder(const EncodingModel& model);

 private:
  std::unique_ptr<Context> context_;
  std::unique_ptr<FeatureExtractor> extractor_;
};

/// Fisher vectors of the entries (zero rows for entries without features), in batches.
RowMatrixF encodeReferences(FisherEncoder& encoder, const std::vector<ReferenceEntry>& entries,
                            const ProgressFn& progress = {});

/// LSH tables over the Fisher vectors, serialised for the index file. Rows of references
/// without features are zero and never hashed (pipeline/lsh.hpp).
std::vector<uint8_t> buildLshTables(const RowMatrixF& fisher, const LshParams& options);

/// Trains a vocabulary on the references' descriptors (sampled evenly with the seed), quantises
/// every reference's keypoints into its `words` and builds the inverted file: what descriptor-
/// level voting needs. Replaces a vocabulary the index had. `log` receives one line per phase.
void buildVocabulary(IndexContents& index, const VocabularyOptions& options, const PhaseProgress& progress,
                     const std::function<void(const std::string&)>& log);

/// The whole build: extract, train (on all references' descriptors), encode, hash, and the
/// vocabulary when options.voting.
/// `log` receives one line per phase and per problem.
IndexContents buildIndex(const std::vector<ImageSource>& sources, const IndexBuildOptions& options,
                         IndexBackend& backend, const PhaseProgress& progress,
                         const std::function<void(const std::string&)>& log);

/// Adds `entries` (already extracted with settings compatible with the index's model) to
/// `index`, encoding them with `encoder` and re-hashing: the same tables a rebuild would give.
/// With a vocabulary, their keypoints are quantised and the inverted file rebuilt (the
/// vocabulary itself is not retrained).
void addReferences(IndexContents& index, std::vector<ReferenceEntry> entries, FisherEncoder& encoder);

/// addReferences to the file instead of contents: `entries` encoded and quantised as there, then
/// appended to the index's journal (appendJournal; the caller holds the IndexLock), in the time
/// of their own bytes. IndexFile::open of the path serves them; the next rewrite folds them in.
void appendReferences(const IndexFile& index, std::vector<ReferenceEntry> entries, FisherEncoder& encoder);

/// jaguar-index merge: throws std::invalid_argument, naming both files, unless `other`'s
/// references can join `index` by addReferences (their words are quantised again there): the
/// same SIFT settings (and extractor, unless AllowOther) and the same tilted views.
void checkMergeable(const IndexContents& index, const IndexContents& other, ExtractorPolicy policy,
                    const std::string& index_name, const std::string& other_name);

/// Removes the references with these ids; throws std::invalid_argument (changing nothing) for
/// an unknown id.
void removeReferences(IndexContents& index, const std::vector<std::string>& ids);

}  // namespace jaguar
