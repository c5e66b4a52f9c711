// jaguar-index: builds, inspects, verifies and updates reference index files.

#include <unistd.h>
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "index_builder/builder.hpp"
#include "index_builder/index_file.hpp"
#include "index_builder/index_lock.hpp"
#include "index_builder/progress.hpp"
#include "pipeline/allocator.hpp"
#include "recognition/rating.hpp"
#include "recognition/recognizer.hpp"

using namespace jaguar;
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

void logLine(const std::string& line) { std::fprintf(stderr, "jaguar-index: %s\n", line.c_str()); }

// Image files (id: the file name without its extension), folders and CSVs, as add and rate take them.
std::vector<ImageSource> imageSources(const std::vector<std::string>& inputs) {
  std::vector<ImageSource> sources;
  for (const std::string& a : inputs) {
    if (fs::is_directory(a) || fs::path(a).extension() == ".csv") {
      for (ImageSource& s : listImages(a)) sources.push_back(std::move(s));
    } else {
      sources.push_back({fs::path(a).stem().string(), fs::path(a).filename().string(), a});
    }
  }
  return sources;
}

// jaguar-index rate: each image's score and, with an index, the references it is too close to.
int runRate(const std::vector<std::string>& inputs, const std::string& index_path,
            const std::string& backend_name, bool json_lines) {
  const std::vector<ImageSource> sources = imageSources(inputs);
  std::unique_ptr<IndexFile> index;
  if (!index_path.empty()) index = std::make_unique<IndexFile>(IndexFile::open(index_path));
  IndexBackend backend(backend_name, index ? index->model().features.sift : SiftOptions{});
  std::unique_ptr<Recognizer> recognizer;
  if (index)
    recognizer = std::make_unique<Recognizer>(*index, backend.context(), ExtractorPolicy::AllowOther);
  int failures = 0;
  for (const ImageSource& s : sources) {
    const cv::Mat image = cv::imread(s.path, cv::IMREAD_COLOR);
    if (image.empty()) {
      logLine("cannot read " + s.path);
      ++failures;
      continue;
    }
    const Rating r = rateReference(image, backend.extractor());
    std::vector<SimilarReference> similar;
    if (recognizer) similar = similarReferences(*recognizer, image, index->find(s.id) >= 0 ? s.id : "");
    if (json_lines) {
      nlohmann::json j = {{"image", s.path},    {"id", s.id},
                          {"score", r.score},   {"features", r.features},
                          {"views", r.correct}, {"similar", nlohmann::json::array()}};
      for (const SimilarReference& d : similar)
        j["similar"].push_back({{"id", d.id}, {"inliers", d.inliers}, {"share", d.share}});
      std::printf("%s\n", j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
      continue;
    }
    std::string views;
    for (int c : r.correct) views += (views.empty() ? "" : " ") + std::to_string(c);
    std::printf("%s: score %d/100 (%d features; correct matches per view, large to small: %s)",
                s.path.c_str(), r.score, r.features, views.c_str());
    for (size_t i = 0; i < similar.size(); ++i)
      std::printf("%s%s (%d inliers, %.0f%% of its features)", i ? ", " : "; too close to ",
                  similar[i].id.c_str(), similar[i].inliers, 100 * similar[i].share);
    std::printf("\n");
  }
  return failures ? 1 : 0;
}

// A progress bar of its own (label, rate, ETA) for each phase of a build.
ProgressFn progressBars(const std::string& phase, const std::string& unit) {
  auto bar = std::make_shared<ProgressBar>(phase, unit);
  return [bar](size_t done, size_t total) { (*bar)(done, total); };
}

// The writer's lock on `path` for this command (a running server that takes updates holds it).
IndexLock takeLock(const std::string& path) {
  IndexLock lock = IndexLock::acquire(path, "jaguar-index (pid " + std::to_string(::getpid()) + ")");
  if (lock.removedTemporaries() > 0)
    logLine("removed " + std::to_string(lock.removedTemporaries()) + " temporary files of an interrupted write of " +
            path);
  return lock;
}

std::string megabytes(uint64_t bytes) {
  std::ostringstream s;
  s.precision(bytes >= 10'000'000 ? 0 : 2);
  s << std::fixed << double(bytes) / 1e6 << " MB";
  return s.str();
}

int runInfo(const std::string& path) {
  const IndexFile f = IndexFile::open(path, /*verify_checksums=*/false);
  if (!f.journalProblem().empty())
    std::fprintf(stderr, "jaguar-index: warning: %s\n", f.journalProblem().c_str());
  size_t searchable = 0, features = 0;
  for (size_t i = 0; i < f.size(); ++i) {
    searchable += f.reference(i).searchable;
    features += f.keypoints(i).size();
  }
  const EncodingModel& m = f.model();
  std::printf("%s: Jaguar index, format %u, %s\n", path.c_str(), f.formatVersion(),
              megabytes(f.fileSize()).c_str());
  std::printf("references: %zu (%zu searchable), %zu features (%.0f per reference)\n", f.size(), searchable,
              features, f.size() ? double(features) / double(f.size()) : 0.0);
  std::printf("features: %s\n", m.features.describe().c_str());
  std::printf("encoding: PCA %d -> %d, GMM %d components, Fisher vectors of %d dims\n", m.pca.inputDims(),
              m.pca.outputDims(), m.gmm.components(), m.fisherDims());
  if (f.tiltViews() > 0)
    std::printf("tilted views: %d per reference (their features included)\n", f.tiltViews());
  if (const Vocabulary* v = f.vocabulary())
    std::printf("vocabulary: %u words (tree of branching %d, depth %d): descriptor-level voting\n",
                v->words(), v->branching(), v->depth());
  else
    std::printf(
        "vocabulary: none (recognition has the Fisher-vector shortlist only; add one: jaguar-index vocab)\n");
  if (f.journalReferences() > 0)
    std::printf("added online: %zu of the references, in %s (%s; jaguar-index compact folds them in)\n",
                f.journalReferences(), journalPath(path).c_str(), megabytes(f.journalBytes()).c_str());
  std::printf("%-10s %14s %14s  %s\n", "section", "offset", "bytes", "checksum");
  for (const SectionInfo& s : f.sections())
    std::printf("%-10s %14llu %14llu  %016llx\n", s.name.c_str(), (unsigned long long)s.offset,
                (unsigned long long)s.length, (unsigned long long)s.checksum);
  return 0;
}

int runVerify(const std::string& path) {
  const auto t0 = Clock::now();
  const IndexFile f = IndexFile::open(path, /*verify_checksums=*/true);
  if (!f.journalProblem().empty())
    std::fprintf(stderr, "jaguar-index: warning: %s\n", f.journalProblem().c_str());
  std::printf("%s: ok (%zu sections, %zu references, %s, checked in %.2f s)\n", path.c_str(),
              f.sections().size(), f.size(), megabytes(f.fileSize()).c_str(),
              std::chrono::duration<double>(Clock::now() - t0).count());
  if (f.journalReferences() > 0)  // its records' checksums were checked as it was read
    std::printf("%s: ok (%zu references added online, %s)\n", journalPath(path).c_str(),
                f.journalReferences(), megabytes(f.journalBytes()).c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();  // pipeline/allocator.hpp: SIFT's buffers are reused, not faulted in again
  CLI::App app{
      "jaguar-index: builds and maintains reference index files, which recognition memory-maps.\n"
      "Device: JAGUAR_VK_DEVICE (index or name); validation: JAGUAR_VK_VALIDATION=1."};
  app.set_version_flag("--version", "jaguar-index " JAGUAR_VERSION);
  app.require_subcommand(1);

  IndexBuildOptions build;
  std::vector<std::string> images;
  std::string out;
  CLI::App* cmd_build =
      app.add_subcommand("build", "extract, train PCA and GMM, encode and hash every image");
  cmd_build
      ->add_option(
          "--images", images,
          "a folder of images (searched recursively) or a CSV id,name,path; repeat to combine sources "
          "(ids must stay unique)")
      ->required();
  cmd_build->add_option("--out", out, "the index file to write (replaced atomically)")->required();
  cmd_build->add_option("--backend", build.backend, "vulkan (the device) or cpu (OpenCV SIFT, Eigen)")
      ->capture_default_str()
      ->check(CLI::IsMember({"vulkan", "cpu"}));
  cmd_build->add_option("--max-features", build.sift.max_features, "SIFT features kept per image")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  cmd_build->add_option("--pca-dims", build.training.pca_dims, "PCA output dims")
      ->capture_default_str()
      ->check(CLI::Range(1, 128));
  cmd_build->add_option("--components", build.training.gmm.components, "GMM components")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  cmd_build
      ->add_option("--max-samples", build.training.max_samples, "descriptors sampled to train PCA and GMM")
      ->capture_default_str();
  cmd_build->add_option("--seed", build.training.seed, "seed of the sampling")->capture_default_str();
  cmd_build->add_option("--lsh-tables", build.lsh.tables, "LSH hash tables")->capture_default_str();
  cmd_build->add_option("--lsh-bits", build.lsh.bits, "bits of each table's hash")->capture_default_str();
  cmd_build->add_option("--decode-threads", build.decode_threads, "image decoding threads (0 = all cores)")
      ->capture_default_str();
  cmd_build
      ->add_option(
          "--tilt-views", build.tilt_views,
          "also extract each reference from this many tilted views (rotated, halved along one axis: "
          "60 degrees of tilt), for photos at steep angles; 4 gives ~3.6x the features and ~7x the "
          "extraction work of 0")
      ->capture_default_str()
      ->check(CLI::Range(0, kMaxTiltViews));
  bool no_voting = false;
  cmd_build->add_flag("--no-vocabulary", no_voting,
                      "leave out the visual vocabulary (recognition then has only the paper's Fisher-vector "
                      "shortlist, --mode paper)");
  const auto vocabularyOptions = [](CLI::App* cmd, VocabularyOptions& v) {
    cmd->add_option("--vocab-branching", v.branching, "children per vocabulary tree node")
        ->capture_default_str()
        ->check(CLI::Range(2, 256));
    cmd->add_option("--vocab-depth", v.depth, "vocabulary tree levels (at most branching^depth words)")
        ->capture_default_str()
        ->check(CLI::Range(1, 8));
    cmd->add_option("--vocab-samples", v.max_samples, "descriptors sampled to train the vocabulary")
        ->capture_default_str()
        ->check(CLI::Range(int64_t(2), int64_t(1) << 40));
  };
  vocabularyOptions(cmd_build, build.vocabulary);

  std::string info_path, verify_path, add_path, remove_path;
  CLI::App* cmd_info = app.add_subcommand("info", "counts, settings, section sizes and checksums");
  cmd_info->add_option("file,--index", info_path, "index file (or --index FILE)")->required();
  CLI::App* cmd_verify = app.add_subcommand("verify", "recompute every section's checksum");
  cmd_verify->add_option("file,--index", verify_path, "index file (or --index FILE)")->required();

  std::vector<std::string> add_images;
  std::string add_backend = "vulkan";
  bool allow_other = false;
  CLI::App* cmd_add = app.add_subcommand(
      "add", "encode more images with the index's PCA and GMM (no retraining) and update its tables");
  cmd_add->add_option("file,--index", add_path, "index file (or --index FILE)")->required();
  cmd_add->add_option("images", add_images, "image files (id = file name without extension), folders or CSVs")
      ->required();
  cmd_add->add_option("--backend", add_backend, "vulkan or cpu")
      ->capture_default_str()
      ->check(CLI::IsMember({"vulkan", "cpu"}));
  cmd_add->add_flag("--allow-other-extractor", allow_other,
                    "accept descriptors of the other SIFT implementation than the index was trained on");
  std::string vocab_path;
  VocabularyOptions vocab;
  CLI::App* cmd_vocab = app.add_subcommand(
      "vocab",
      "train a visual vocabulary for descriptor-level voting from the index's own descriptors and "
      "add it (replacing one it has): no image is read again");
  cmd_vocab->add_option("file,--index", vocab_path, "index file (or --index FILE)")->required();
  vocabularyOptions(cmd_vocab, vocab);
  vocab.seed = build.vocabulary.seed;
  std::string merge_path;
  std::vector<std::string> merge_from;
  CLI::App* cmd_merge = app.add_subcommand(
      "merge",
      "add the references of other index files to an index, from their stored features (no image is "
      "read again), encoded with the index's PCA and GMM and quantised in its vocabulary");
  cmd_merge->add_option("file,--index", merge_path, "index file to add to (or --index FILE)")->required();
  cmd_merge->add_option("from", merge_from, "index files whose references are added")->required();
  cmd_merge->add_flag("--allow-other-extractor", allow_other,
                      "accept descriptors of the other SIFT implementation than the index was trained on");
  std::vector<std::string> remove_ids;
  CLI::App* cmd_remove = app.add_subcommand("remove", "remove references by id and update the tables");
  cmd_remove->add_option("file,--index", remove_path, "index file (or --index FILE)")->required();
  cmd_remove->add_option("ids", remove_ids, "reference ids")->required();

  std::string compact_path;
  CLI::App* cmd_compact = app.add_subcommand(
      "compact",
      "fold the references added online (FILE.adds, the server's journal) into the file itself, and add what "
      "an index of an older version lacks (the signatures that check the votes)");
  cmd_compact->add_option("file,--index", compact_path, "index file (or --index FILE)")
      ->required()
      ->check(CLI::ExistingFile);

  std::vector<std::string> rate_images;
  std::string rate_index, rate_backend = "cpu";
  bool rate_json = false;
  CLI::App* cmd_rate = app.add_subcommand(
      "rate",
      "how recognisable each image would be as a reference, before it is added: a score 0-100 (the share "
      "of simulated phone views of it, large to small in the frame, that keep enough correct matches; "
      "under 50 is often missed when small in the frame) and, with --index, the references it is too "
      "close to (duplicates, which would answer for one another)");
  cmd_rate->add_option("images", rate_images, "image files, folders or CSVs")->required();
  cmd_rate
      ->add_option("--index", rate_index, "index file: its SIFT settings, and the references to compare with")
      ->check(CLI::ExistingFile);
  cmd_rate->add_option("--backend", rate_backend, "vulkan or cpu")
      ->capture_default_str()
      ->check(CLI::IsMember({"vulkan", "cpu"}));
  cmd_rate->add_flag("--json-lines", rate_json, "one JSON object per image on stdout, a line each");

  CLI11_PARSE(app, argc, argv);
  try {
    if (*cmd_rate) return runRate(rate_images, rate_index, rate_backend, rate_json);
    if (*cmd_info) return runInfo(info_path);
    if (*cmd_verify) return runVerify(verify_path);
    if (*cmd_vocab) {
      const IndexLock lock = takeLock(vocab_path);
      const IndexFile f = IndexFile::open(vocab_path, /*verify_checksums=*/true, /*voting=*/false);
      IndexContents index = f.load(IndexFile::Descriptors::Borrowed);  // f lives until written
      buildVocabulary(index, vocab, progressBars, logLine);
      writeIndex(vocab_path, index);
      logLine("wrote " + vocab_path);
      return 0;
    }
    if (*cmd_build) {
      build.voting = !no_voting;
      const auto t0 = Clock::now();
      std::vector<ImageSource> sources;
      std::string from;
      for (const std::string& i : images) {
        for (ImageSource& s : listImages(i)) sources.push_back(std::move(s));
        from += (from.empty() ? "" : " + ") + i;
      }
      requireUniqueIds(sources);  // before any work
      if (sources.empty()) throw std::invalid_argument("no images in " + from);
      logLine(std::to_string(sources.size()) + " images from " + from + ", backend " + build.backend);
      const IndexLock lock = takeLock(out);
      IndexBackend backend(build.backend, build.sift);
      const IndexContents index = buildIndex(sources, build, backend, progressBars, logLine);
      // A journal beside the file replaced holds adds of the old index, perhaps in no other copy.
      if (const std::string journal = journalPath(out); std::filesystem::exists(journal)) {
        std::filesystem::rename(journal, journal + ".replaced");
        logLine("warning: " + journal +
                " held references added online to the index this build replaces; kept as " + journal +
                ".replaced");
      }
      writeIndex(out, index);
      const double s = std::chrono::duration<double>(Clock::now() - t0).count();
      char rate[64];
      std::snprintf(rate, sizeof rate, " s (%.1f images/s)", double(sources.size()) / s);
      logLine("wrote " + out + ": " + std::to_string(index.references.size()) + " references in " +
              std::to_string(int(s + 0.5)) + rate);
      return index.references.empty() ? 1 : 0;
    }
    if (*cmd_add) {
      const IndexLock lock = takeLock(add_path);
      const IndexFile f = IndexFile::open(add_path);
      IndexContents index = f.load(IndexFile::Descriptors::Borrowed);  // f lives until written
      std::vector<ImageSource> sources = imageSources(add_images);
      std::vector<std::string> existing;
      for (const ReferenceEntry& e : index.references) existing.push_back(e.info.id);
      requireUniqueIds(sources, existing);  // before any work
      IndexBackend backend(add_backend, index.model.features.sift);
      requireCompatible(index.model.features, FeatureSettings::of(backend.extractor()),
                        allow_other ? ExtractorPolicy::AllowOther : ExtractorPolicy::RequireSame);
      std::vector<std::string> problems;
      ProgressBar bar("extracting");
      std::vector<ReferenceEntry> entries =
          extractReferences(sources, backend.extractor(), 0, std::ref(bar), problems, index.tilt_views);
      for (const std::string& p : problems) logLine(p);
      const size_t added = entries.size();
      addReferences(index, std::move(entries), *backend.encoder(index.model));
      writeIndex(add_path, index);
      logLine("added " + std::to_string(added) + " references; " + add_path + " now has " +
              std::to_string(index.references.size()));
      return added == sources.size() ? 0 : 1;
    }
    if (*cmd_merge) {
      const IndexLock lock = takeLock(merge_path);
      const IndexFile f = IndexFile::open(merge_path);
      IndexContents index = f.load(IndexFile::Descriptors::Borrowed);  // f lives until written
      std::vector<std::unique_ptr<IndexFile>> sources;                 // as do these
      std::vector<ReferenceEntry> entries;
      for (const std::string& from : merge_from) {
        sources.push_back(std::make_unique<IndexFile>(IndexFile::open(from, true, /*voting=*/false)));
        IndexContents other = sources.back()->load(IndexFile::Descriptors::Borrowed);
        checkMergeable(index, other, allow_other ? ExtractorPolicy::AllowOther : ExtractorPolicy::RequireSame,
                       merge_path, from);
        for (ReferenceEntry& e : other.references) entries.push_back(std::move(e));
      }
      const size_t added = entries.size();
      IndexBackend backend("cpu", index.model.features.sift);
      addReferences(index, std::move(entries), *backend.encoder(index.model));  // refuses repeated ids
      writeIndex(merge_path, index);
      logLine("added " + std::to_string(added) + " references; " + merge_path + " now has " +
              std::to_string(index.references.size()));
      return 0;
    }
    if (*cmd_compact) {
      const IndexLock lock = takeLock(compact_path);
      const IndexFile f = IndexFile::open(compact_path);
      const size_t journalled = f.journalReferences();
      const bool upgrade = f.lacksSignatures();
      if (journalled > 0 || upgrade) writeIndex(compact_path, f.load(IndexFile::Descriptors::Borrowed));
      if (upgrade)
        logLine(compact_path +
                ": made the votes' signatures (written by another version, it had none of this one's)");
      logLine(journalled == 0 ? compact_path + ": no references added online; nothing to fold in"
                              : "folded " + std::to_string(journalled) + " references added online into " +
                                    compact_path + " (" + std::to_string(f.size()) + " in all)");
      return 0;
    }
    if (*cmd_remove) {
      const IndexLock lock = takeLock(remove_path);
      const IndexFile f = IndexFile::open(remove_path);
      IndexContents index = f.load(IndexFile::Descriptors::Borrowed);  // f lives until written
      removeReferences(index, remove_ids);
      writeIndex(remove_path, index);
      logLine("removed " + std::to_string(remove_ids.size()) + " references; " + remove_path + " now has " +
              std::to_string(index.references.size()));
      return 0;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "jaguar-index: error: %s\n", e.what());
    return 1;
  }
  return 1;
}
