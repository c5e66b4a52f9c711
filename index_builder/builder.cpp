#include "index_builder/builder.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <stdexcept>
#include <thread>

#include "index_builder/csv.hpp"
#include "index_builder/reference_id.hpp"
#include "pipeline/parallel.hpp"
#include "pipeline/vulkan_sift.hpp"

namespace jaguar {
namespace fs = std::filesystem;

namespace {

bool isImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  static const std::set<std::string> known = {".jpg",  ".jpeg", ".png", ".bmp", ".tif",
                                              ".tiff", ".webp", ".ppm", ".pgm"};
  return known.count(ext) > 0;
}

}  // namespace

void requireUniqueIds(const std::vector<ImageSource>& sources, const std::vector<std::string>& existing) {
  std::set<std::string> seen(existing.begin(), existing.end());
  if (seen.size() != existing.size()) throw std::invalid_argument("the index itself has duplicate ids");
  for (const ImageSource& s : sources) {
    if (const std::string p = referenceIdProblem(s.id); !p.empty())
      throw std::invalid_argument(p + " (" + s.path + ")");
    if (const std::string p = referenceNameProblem(s.name); !p.empty())
      throw std::invalid_argument(p + " (" + s.path + ")");
    if (!seen.insert(s.id).second)
      throw std::invalid_argument("duplicate id \"" + s.id + "\" (" + s.path + "); ids must be unique");
  }
}

std::vector<ImageSource> listImages(const std::string& source) {
  const fs::path root(source);
  std::vector<ImageSource> out;
  if (fs::is_directory(root)) {
    std::vector<fs::path> files;
    for (const auto& e :
         fs::recursive_directory_iterator(root, fs::directory_options::follow_directory_symlink))
      if (e.is_regular_file() && isImageFile(e.path())) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) {
      fs::path rel = fs::relative(f, root);
      rel.replace_extension();
      out.push_back({rel.generic_string(), f.filename().string(), f.string()});
    }
  } else if (fs::is_regular_file(root)) {
    const fs::path base = root.has_parent_path() ? root.parent_path() : fs::path(".");
    for (const std::vector<std::string>& r : readCsv(source, {"id", "name", "path"})) {
      const fs::path p = fs::path(r[2]).is_absolute() ? fs::path(r[2]) : base / r[2];
      out.push_back({r[0], r[1], p.string()});
    }
  } else {
    throw std::invalid_argument("no folder or CSV file " + source);
  }
  requireUniqueIds(out);
  return out;
}

namespace {

// The features of view j of `views` (rotated by j x 180 / views degrees, halved along x), the
// keypoints mapped back into `image`'s pixels (those that land outside are dropped).
Features tiltedView(const cv::Mat& image, int j, int views, FeatureExtractor& extractor) {
  const double phi = 180.0 * j / views;
  const cv::Point2f c(float(image.cols) / 2, float(image.rows) / 2);
  cv::Mat R = cv::getRotationMatrix2D(c, phi, 1.0);
  const cv::Rect2f box =
      cv::RotatedRect(c, cv::Size2f(float(image.cols), float(image.rows)), float(phi)).boundingRect2f();
  R.at<double>(0, 2) += box.width / 2.0 - c.x;
  R.at<double>(1, 2) += box.height / 2.0 - c.y;
  cv::Mat rotated, view;
  cv::warpAffine(image, rotated, R, cv::Size(int(std::ceil(box.width)), int(std::ceil(box.height))),
                 cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::resize(rotated, view, cv::Size(std::max(16, rotated.cols / 2), std::max(16, rotated.rows)), 0, 0,
             cv::INTER_AREA);
  const double sx = double(view.cols) / rotated.cols;
  cv::Mat back;
  cv::invertAffineTransform(R, back);
  const cv::Matx23d B(back);
  const Features g = extractor.extract(view);
  Features f;
  for (size_t i = 0; i < g.keypoints.size(); ++i) {
    Keypoint k = g.keypoints[i];
    const double rx = (k.x + 0.5) / sx - 0.5, ry = k.y;  // pixel centres stay pixel centres
    const double x = B(0, 0) * rx + B(0, 1) * ry + B(0, 2), y = B(1, 0) * rx + B(1, 1) * ry + B(1, 2);
    if (x < 0 || y < 0 || x > image.cols - 1 || y > image.rows - 1) continue;
    k.x = float(x);
    k.y = float(y);
    f.keypoints.push_back(k);
    f.descriptors.push_back(g.descriptors.row(int(i)));
  }
  return f;
}

// The image's own features, then those of its tilted views. Where the extractor can be cloned
// (the CPU one), the views are extracted on all cores, each thread with its own clone: a 4-view
// reference is five extractions.
Features referenceFeatures(const cv::Mat& image, FeatureExtractor& extractor, int tilt_views) {
  std::vector<Features> parts(size_t(1 + tilt_views));
  std::unique_ptr<FeatureExtractor> first = tilt_views > 0 ? extractor.clone() : nullptr;
  if (!first) {
    parts[0] = extractor.extract(image);
    for (int j = 0; j < tilt_views && parts[0].size() > 0; ++j)
      parts[size_t(j) + 1] = tiltedView(image, j, tilt_views, extractor);
  } else {
    std::atomic<int> next{0};
    parallelFor(
        int64_t(parts.size()),
        [&](int64_t begin, int64_t) {
          const std::unique_ptr<FeatureExtractor> own = begin == 0 ? std::move(first) : extractor.clone();
          for (int t; (t = next++) < int(parts.size());)
            parts[size_t(t)] = t == 0 ? own->extract(image) : tiltedView(image, t - 1, tilt_views, *own);
        },
        1);
  }
  Features f = std::move(parts[0]);
  if (f.size() == 0) return f;  // no views of a flat image either
  for (size_t j = 1; j < parts.size(); ++j) {
    f.keypoints.insert(f.keypoints.end(), parts[j].keypoints.begin(), parts[j].keypoints.end());
    if (!parts[j].descriptors.empty()) f.descriptors.push_back(parts[j].descriptors);
  }
  return f;
}

void checkTiltViews(int tilt_views) {
  if (tilt_views < 0 || tilt_views > kMaxTiltViews)
    throw std::invalid_argument("tilt_views must lie in [0, " + std::to_string(kMaxTiltViews) + "]");
}

}  // namespace

ReferenceEntry makeReferenceEntry(const std::string& id, const std::string& name, const cv::Mat& image,
                                  FeatureExtractor& extractor, int tilt_views) {
  checkTiltViews(tilt_views);
  cv::Mat eight = image;
  if (image.depth() != CV_8U)  // 16-bit PNG/TIFF: scale to 8 bits
    image.convertTo(eight, CV_8U, image.depth() == CV_16U ? 1.0 / 257 : 1.0);
  Features f = referenceFeatures(eight, extractor, tilt_views);
  ReferenceEntry e;
  e.info = {id, name, eight.cols, eight.rows, f.size() > 0, {}};
  e.keypoints = std::move(f.keypoints);
  // As bytes, exact for SIFT's integer values: a quarter of the memory for a whole reference
  // set, and what the index file stores.
  f.descriptors.convertTo(e.descriptors, CV_8U);
  return e;
}

std::vector<ReferenceEntry> extractReferences(const std::vector<ImageSource>& sources,
                                              FeatureExtractor& extractor, int decode_threads,
                                              const ProgressFn& progress, std::vector<std::string>& problems,
                                              int tilt_views) {
  const size_t n = sources.size();
  const size_t threads =
      decode_threads > 0 ? size_t(decode_threads) : std::max<size_t>(1, std::thread::hardware_concurrency());
  const size_t window = 2 * threads + 2;  // decoded images waiting at most: bounded memory
  struct Slot {
    cv::Mat image;
    std::string error;
    bool ready = false;
  };
  std::vector<Slot> slots(n);
  std::mutex mutex;
  std::condition_variable changed;
  size_t next = 0, consumed = 0;
  bool stop = false;

  auto worker = [&] {
    for (;;) {
      size_t i;
      {
        std::unique_lock lock(mutex);
        changed.wait(lock, [&] { return stop || next >= n || next < consumed + window; });
        if (stop || next >= n) return;
        i = next++;
      }
      Slot s;
      try {
        s.image = cv::imread(sources[i].path, cv::IMREAD_UNCHANGED);
        if (s.image.empty()) s.error = fs::exists(sources[i].path) ? "cannot decode" : "no such file";
      } catch (const std::exception& e) {
        s.error = std::string("cannot decode: ") + e.what();
      }
      {
        std::lock_guard lock(mutex);
        slots[i].image = std::move(s.image);
        slots[i].error = std::move(s.error);
        slots[i].ready = true;
      }
      changed.notify_all();
    }
  };
  std::vector<std::thread> pool;
  for (size_t t = 0; t < std::min(threads, n); ++t) pool.emplace_back(worker);
  auto join = [&] {
    {
      std::lock_guard lock(mutex);
      stop = true;
    }
    changed.notify_all();
    for (std::thread& t : pool) t.join();
  };

  std::vector<ReferenceEntry> out;
  try {
    for (size_t i = 0; i < n; ++i) {
      Slot slot;
      {
        std::unique_lock lock(mutex);
        changed.wait(lock, [&] { return slots[i].ready; });
        slot = std::move(slots[i]);
        consumed = i + 1;
      }
      changed.notify_all();
      const ImageSource& src = sources[i];
      if (!slot.error.empty()) {
        problems.push_back(src.path + ": " + slot.error + "; skipped");
      } else {
        try {
          ReferenceEntry e = makeReferenceEntry(src.id, src.name, slot.image, extractor, tilt_views);
          if (!e.info.searchable)
            problems.push_back(src.path +
                               ": no features (a flat image?); kept but never returned by a search");
          out.push_back(std::move(e));
        } catch (const std::invalid_argument& e) {
          problems.push_back(src.path + ": " + e.what() + "; skipped");
        }
      }
      if (progress) progress(i + 1, n);
    }
  } catch (...) {
    join();
    throw;
  }
  join();
  return out;
}

void IndexBuildOptions::check() const {
  if (backend != "vulkan" && backend != "cpu")
    throw std::invalid_argument("backend must be vulkan or cpu, got \"" + backend + "\"");
  sift.check();
  training.gmm.check();
  lsh.check();
  if (decode_threads < 0) throw std::invalid_argument("decode_threads must be >= 0");
  if (voting) vocabulary.check();
  checkTiltViews(tilt_views);
}

IndexBackend::IndexBackend(const std::string& backend, const SiftOptions& sift) {
  if (backend == "vulkan") {
    context_ = std::make_unique<Context>();
    extractor_ = std::make_unique<VulkanSift>(*context_, sift);
  } else if (backend == "cpu") {
    extractor_ = std::make_unique<OpenCvSift>(sift);
  } else {
    throw std::invalid_argument("backend must be vulkan or cpu, got \"" + backend + "\"");
  }
}

IndexBackend::~IndexBackend() = default;

std::unique_ptr<FisherEncoder> IndexBackend::encoder(const EncodingModel& model) {
  if (context_) return std::make_unique<VulkanFisherEncoder>(*context_, model);
  return std::make_unique<CpuFisherEncoder>(model);
}

RowMatrixF encodeReferences(FisherEncoder& encoder, const std::vector<ReferenceEntry>& entries,
                            const ProgressFn& progress) {
  RowMatrixF out(Eigen::Index(entries.size()), encoder.model().fisherDims());
  constexpr size_t kBatch = 64;
  for (size_t b = 0; b < entries.size(); b += kBatch) {
    const size_t e = std::min(entries.size(), b + kBatch);
    std::vector<cv::Mat> sets;
    for (size_t i = b; i < e; ++i) sets.push_back(entries[i].descriptors);
    out.middleRows(Eigen::Index(b), Eigen::Index(e - b)) = encoder.encodeBatch(sets);
    if (progress) progress(e, entries.size());
  }
  return out;
}

std::vector<uint8_t> buildLshTables(const RowMatrixF& fisher, const LshParams& options) {
  const VectorSet vectors{fisher.data(), fisher.rows(), int(fisher.cols())};
  return LshIndex(vectors, options).serialize();
}

namespace {

// Logs "what in N s" per phase of a long job, timing each from the end of the one before.
class PhaseLog {
 public:
  explicit PhaseLog(const std::function<void(const std::string&)>& log) : log_(log) {}
  void operator()(const std::string& what) {
    const auto now = std::chrono::steady_clock::now();
    char s[32];
    std::snprintf(s, sizeof s, " in %.1f s", std::chrono::duration<double>(now - t0_).count());
    t0_ = now;
    if (log_) log_(what + s);
  }

 private:
  const std::function<void(const std::string&)>& log_;
  std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
};

ProgressFn phaseProgress(const PhaseProgress& progress, const char* phase, const char* unit) {
  return progress ? progress(phase, unit) : ProgressFn();
}

}  // namespace

IndexContents buildIndex(const std::vector<ImageSource>& sources, const IndexBuildOptions& options,
                         IndexBackend& backend, const PhaseProgress& progress,
                         const std::function<void(const std::string&)>& log) {
  options.check();
  requireUniqueIds(sources);
  std::vector<std::string> problems;
  IndexContents index;
  PhaseLog phase(log);
  index.references =
      extractReferences(sources, backend.extractor(), options.decode_threads,
                        phaseProgress(progress, "extracting", "images"), problems, options.tilt_views);
  index.tilt_views = options.tilt_views;
  for (const std::string& p : problems) log(p);
  size_t features = 0;
  std::vector<cv::Mat> descriptors;
  for (const ReferenceEntry& e : index.references) {
    descriptors.push_back(e.descriptors);
    features += e.keypoints.size();
  }
  phase("extracted " + std::to_string(features) + " features of " + std::to_string(index.references.size()) +
        " references");
  EncodingTrainingOptions training = options.training;
  // EM may converge before its last iteration: the bar ends at the iterations it ran.
  const ProgressFn em = phaseProgress(progress, "training the GMM", "EM iterations");
  int iterations = 0;
  if (em)
    training.gmm.progress = [&](int it, double) {
      iterations = it;
      em(size_t(it), size_t(training.gmm.max_iterations));
    };
  index.model = trainEncodingModel(descriptors, FeatureSettings::of(backend.extractor()), training);
  if (em && iterations < training.gmm.max_iterations) em(size_t(iterations), size_t(iterations));
  phase("trained PCA and GMM");
  index.fisher = encodeReferences(*backend.encoder(index.model), index.references,
                                  phaseProgress(progress, "encoding Fisher vectors", "references"));
  phase("encoded Fisher vectors");
  index.lsh = buildLshTables(index.fisher, options.lsh);
  phase("built LSH tables");
  if (options.voting) buildVocabulary(index, options.vocabulary, progress, log);
  return index;
}

namespace {

// Every entry's words in `vocabulary`. A reference's few hundred keypoints are too few for
// quantize() to use more than one core: entries in parallel instead, a batch at a time
// between progress reports.
void quantizeEntries(const Vocabulary& vocabulary, std::span<ReferenceEntry> entries,
                     const ProgressFn& progress = {}) {
  constexpr size_t kBatch = 256;
  for (size_t b = 0; b < entries.size(); b += kBatch) {
    const size_t e = std::min(entries.size(), b + kBatch);
    parallelFor(
        int64_t(e - b),
        [&](int64_t i0, int64_t i1) {
          for (int64_t i = i0; i < i1; ++i) {
            ReferenceEntry& entry = entries[b + size_t(i)];
            entry.words = vocabulary.quantize(entry.descriptors, 1, &entry.signatures);
          }
        },
        1);
    if (progress) progress(e, entries.size());
  }
}

// The inverted file over the entries' words.
std::vector<uint8_t> invertedFileOf(const IndexContents& index, uint32_t words) {
  std::vector<std::span<const uint32_t>> rows;
  for (const ReferenceEntry& e : index.references)
    rows.push_back(e.info.searchable ? std::span<const uint32_t>(e.words) : std::span<const uint32_t>{});
  return InvertedFile::build(words, rows);
}

}  // namespace

void buildVocabulary(IndexContents& index, const VocabularyOptions& options, const PhaseProgress& progress,
                     const std::function<void(const std::string&)>& log) {
  options.check();
  PhaseLog phase(log);
  std::vector<cv::Mat> per_image;
  for (const ReferenceEntry& e : index.references) per_image.push_back(e.descriptors);
  RowMatrixF samples = sampleDescriptors(per_image, uint64_t(options.max_samples), options.seed);
  const cv::Mat sample_mat(int(samples.rows()), int(samples.cols()), CV_32F, samples.data());
  // Training counts a descriptor once per level it passes: reported per descriptor.
  const ProgressFn train = phaseProgress(progress, "training the vocabulary", "descriptors");
  const size_t levels = size_t(options.depth);
  const Vocabulary vocabulary = Vocabulary::train(
      sample_mat, options,
      train ? VocabularyProgress([&](size_t done, size_t total) { train(done / levels, total / levels); })
            : VocabularyProgress());
  samples.resize(0, 0);
  phase("trained a vocabulary of " + std::to_string(vocabulary.words()) + " words on " +
        std::to_string(sample_mat.rows) + " descriptors");
  quantizeEntries(vocabulary, index.references, phaseProgress(progress, "quantising", "references"));
  index.vocabulary = vocabulary.serialize();
  index.inverted = invertedFileOf(index, vocabulary.words());
  phase("quantised every keypoint and built the inverted file");
}

void addReferences(IndexContents& index, std::vector<ReferenceEntry> entries, FisherEncoder& encoder) {
  std::vector<std::string> existing;
  for (const ReferenceEntry& e : index.references) existing.push_back(e.info.id);
  std::vector<ImageSource> added;
  for (const ReferenceEntry& e : entries) added.push_back({e.info.id, e.info.name, e.info.id});
  requireUniqueIds(added, existing);
  const RowMatrixF fv = encodeReferences(encoder, entries);
  const Eigen::Index old_rows = index.fisher.rows();
  RowMatrixF all(old_rows + fv.rows(), index.model.fisherDims());
  if (old_rows > 0) all.topRows(old_rows) = index.fisher;
  if (fv.rows() > 0) all.bottomRows(fv.rows()) = fv;
  index.fisher = std::move(all);
  if (!index.vocabulary.empty()) {
    // Borrowed: the centres (~280 MB at 10k references) stay in index.vocabulary.
    const Vocabulary vocabulary = Vocabulary::deserialize(index.vocabulary, /*borrow=*/true);
    quantizeEntries(vocabulary, entries);
    for (ReferenceEntry& e : entries) index.references.push_back(std::move(e));
    index.inverted = invertedFileOf(index, vocabulary.words());
  } else {
    for (ReferenceEntry& e : entries) {
      e.words.clear();  // words of another index's vocabulary mean nothing here
      e.signatures.clear();
      index.references.push_back(std::move(e));
    }
  }
  LshIndex lsh = LshIndex::borrow(index.lsh, {index.fisher.data(), old_rows, int(index.fisher.cols())});
  lsh.append({index.fisher.data(), index.fisher.rows(), int(index.fisher.cols())});
  index.lsh = lsh.serialize();
}

void appendReferences(const IndexFile& index, std::vector<ReferenceEntry> entries, FisherEncoder& encoder) {
  // The new ids checked among themselves, then looked up in the index (not every id of the
  // index copied into a set at each add).
  std::vector<ImageSource> added;
  for (const ReferenceEntry& e : entries) added.push_back({e.info.id, e.info.name, e.info.id});
  requireUniqueIds(added, {});
  for (const ImageSource& a : added)
    if (index.find(a.id) >= 0)
      throw std::invalid_argument("duplicate id \"" + a.id + "\" (" + a.path + "); ids must be unique");
  const RowMatrixF fisher = encodeReferences(encoder, entries);
  if (index.vocabulary())
    quantizeEntries(*index.vocabulary(), entries);
  else
    for (ReferenceEntry& e : entries) {
      e.words.clear();
      e.signatures.clear();
    }
  appendJournal(index, entries, fisher);
}

void checkMergeable(const IndexContents& index, const IndexContents& other, ExtractorPolicy policy,
                    const std::string& index_name, const std::string& other_name) {
  try {
    requireCompatible(index.model.features, other.model.features, policy);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(other_name + " cannot join " + index_name + ": " + e.what());
  }
  if (other.tilt_views != index.tilt_views)
    throw std::invalid_argument(other_name + " holds " + std::to_string(other.tilt_views) +
                                " tilted views per reference, " + index_name + " " +
                                std::to_string(index.tilt_views) + ": their references would not be alike");
}

void removeReferences(IndexContents& index, const std::vector<std::string>& ids) {
  std::set<int64_t> rows;
  for (const std::string& id : ids) {
    const auto it = std::find_if(index.references.begin(), index.references.end(),
                                 [&](const ReferenceEntry& e) { return e.info.id == id; });
    if (it == index.references.end()) throw std::invalid_argument("no reference with id \"" + id + "\"");
    rows.insert(it - index.references.begin());
  }
  const std::vector<int64_t> removed(rows.begin(), rows.end());
  const Eigen::Index old_rows = index.fisher.rows();
  LshIndex lsh = LshIndex::borrow(index.lsh, {index.fisher.data(), old_rows, int(index.fisher.cols())});
  RowMatrixF kept(old_rows - Eigen::Index(removed.size()), index.model.fisherDims());
  std::vector<ReferenceEntry> refs;
  for (Eigen::Index r = 0, k = 0; r < old_rows; ++r)
    if (!rows.count(r)) {
      kept.row(k++) = index.fisher.row(r);
      refs.push_back(std::move(index.references[size_t(r)]));
    }
  lsh.removeRows(removed, {kept.data(), kept.rows(), int(kept.cols())});
  index.lsh = lsh.serialize();
  index.fisher = std::move(kept);
  index.references = std::move(refs);
  if (!index.inverted.empty())
    index.inverted = invertedFileOf(index, InvertedFile::borrow(index.inverted).words());
}

}  // namespace jaguar
