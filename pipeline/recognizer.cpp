#include "pipeline/recognizer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <jaguar/shaders.hpp>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <thread>

#include "pipeline/vulkan_sift.hpp"

namespace jaguar {
namespace {

using Clock = std::chrono::steady_clock;

// Device time of a stage: its kernels' timestamp intervals (VulkanSift also reports its host
// total, "total (host clock)", which is not device time).
double deviceMs(const std::vector<StageTime>& times) {
  double ms = 0;
  for (const StageTime& t : times)
    if (t.label.find("host clock") == std::string::npos) ms += t.ms;
  return ms;
}

}  // namespace

const char* modeName(RecognitionMode mode) { return mode == RecognitionMode::Paper ? "paper" : "voting"; }

RecognitionMode parseMode(const std::string& name) {
  if (name == "paper") return RecognitionMode::Paper;
  if (name == "voting") return RecognitionMode::Voting;
  throw std::invalid_argument("mode must be paper or voting, got \"" + name + "\"");
}

void RecognizeOptions::check() const {
  if (k < 1 || k > 100) throw std::invalid_argument("RecognizeOptions::k must lie in [1, 100]");
  if (min_inliers < 4)
    throw std::invalid_argument("RecognizeOptions::min_inliers must be at least 4 (a homography)");
  MatchOptions{ratio}.check();
  if (!(ransac_px > 0)) throw std::invalid_argument("RecognizeOptions::ransac_px must be positive");
  if (word_alternatives < 1) throw std::invalid_argument("RecognizeOptions::word_alternatives must be >= 1");
  votes.check();
  if (guided_min_inliers < 0 || (guided_min_inliers > 0 && guided_min_inliers < 4))
    throw std::invalid_argument("RecognizeOptions::guided_min_inliers must be 0 (off) or at least 4");
  guided.check();
  if (min_cells < 0 || min_cells > 16)
    throw std::invalid_argument("RecognizeOptions::min_cells must lie in [0, 16]");
  if (enough_inliers < 0) throw std::invalid_argument("RecognizeOptions::enough_inliers must be >= 0");
  if (exact_search_below < 0)
    throw std::invalid_argument("RecognizeOptions::exact_search_below must be >= 0");
  if (!(retry_scale >= 0 && retry_scale < 1))
    throw std::invalid_argument("RecognizeOptions::retry_scale must lie in [0, 1)");
  for (double s : equalised_retry_scales)
    if (!(s > 0 && s <= 1))
      throw std::invalid_argument("RecognizeOptions::equalised_retry_scales must lie in (0, 1]");
  if (retry_min_pixels < 256)
    throw std::invalid_argument("RecognizeOptions::retry_min_pixels must be >= 256");
  if (max_frame_pixels < 4096)
    throw std::invalid_argument("RecognizeOptions::max_frame_pixels must be at least 4096");
}

std::vector<RetryStep> RecognizeOptions::retries() const {
  std::vector<RetryStep> steps;
  if (retry_scale > 0) steps.push_back({retry_scale, false});
  for (double s : equalised_retry_scales) steps.push_back({s, true});
  if (fisher_retry) steps.push_back({1, false, true});
  return steps;
}

RecognizeOptions RecognizeOptions::withoutRetries() const {
  RecognizeOptions o = *this;
  o.retry_scale = 0;
  o.equalised_retry_scales.clear();
  o.fisher_retry = false;
  return o;
}

Recognizer::Recognizer(const ReferenceDatabase& database, Context* context, ExtractorPolicy policy)
    : database_(&database),
      context_(context),
      lsh_(LshIndex::borrow(database.lshBytes(), database.fisherVectors())) {
  const EncodingModel& model = database.model();
  if (context) {
    extractor_ = std::make_unique<VulkanSift>(*context, model.features.sift);
    encoder_ = std::make_unique<VulkanFisherEncoder>(*context, model);
    matcher_ = std::make_unique<VulkanMatcher>(*context);
  } else {
    extractor_ = std::make_unique<OpenCvSift>(model.features.sift);
    encoder_ = std::make_unique<CpuFisherEncoder>(model);
    matcher_ = std::make_unique<CpuMatcher>();
  }
  requireCompatible(model.features, FeatureSettings::of(*extractor_), policy);
}

Recognizer::~Recognizer() = default;

void Recognizer::setDatabase(const ReferenceDatabase& database) {
  if (database.model().serialize() != database_->model().serialize())
    throw std::invalid_argument(
        "Recognizer::setDatabase: the new references use another encoding model; make a new recognizer");
  lsh_ = LshIndex::borrow(database.lshBytes(), database.fisherVectors());
  exact_.reset();
  descriptor_rows_.clear();
  database_ = &database;
}

std::string Recognizer::backend() const { return context_ ? "vulkan" : "cpu"; }

size_t preloadListedKernels(Context& context) {
  std::map<std::pair<uint64_t, uint32_t>, std::span<const uint32_t>> shaders;
  for (const shaders::Shader& s : shaders::all())
    shaders[{spirvHash(s.spirv), uint32_t(s.spirv.size())}] = s.spirv;
  return context.preloadKernels(
      [&](uint64_t hash, uint32_t words) {
        const auto it = shaders.find({hash, words});
        return it == shaders.end() ? std::span<const uint32_t>() : it->second;
      },
      std::max(1u, std::thread::hardware_concurrency()));
}

void Recognizer::warmUp(const RecognizeOptions& options, int part, int parts,
                        const std::function<void(int, int)>& progress) {
  options.check();
  auto* sift = dynamic_cast<VulkanSift*>(extractor_.get());
  const int sizes = sift ? int(sift->warmUpSizes(options.max_frame_pixels).size()) : 0;
  const int mine = sizes > part ? (sizes - part + parts - 1) / parts : 0;
  // The recognition: one share's (the kernels are the context's), or every share's on the CPU.
  const bool recognition = part == 0 || !sift;
  const int total = mine + (recognition ? 1 : 0);
  if (sift)
    sift->warmUp(options.max_frame_pixels, part, parts, [&](int done, int) {
      if (progress) progress(done, total);
    });
  if (!recognition) return;
  // The paper's shortlist of a frame of generated blobs, without retries: the encoder, and the
  // matcher that verifies either shortlist's candidates (the retries' sizes are among the
  // extractor's above).
  cv::RNG rng(31);
  cv::Mat noise(360, 480, CV_8UC3), frame;
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, frame, cv::Size(0, 0), 1.5);
  RecognizeOptions o = options.withoutRetries();
  o.mode = RecognitionMode::Paper;
  recognize(frame, o);
  if (progress) progress(total, total);
}

Recognition Recognizer::recognize(std::span<const uint8_t> encoded, const RecognizeOptions& options) {
  const auto t0 = Clock::now();
  if (encoded.empty()) throw std::invalid_argument("empty image");
  const cv::Mat bytes(1, int(encoded.size()), CV_8U, const_cast<uint8_t*>(encoded.data()));
  cv::Mat image;
  try {
    image = cv::imdecode(bytes, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw std::invalid_argument(std::string("the image does not decode: ") + e.what());
  }
  if (image.empty())
    throw std::invalid_argument("the image does not decode (not a JPEG or PNG, or truncated)");
  return run(image, options, msSince(t0));
}

Recognition Recognizer::recognize(const cv::Mat& image, const RecognizeOptions& options) {
  return run(image, options, 0);
}

namespace {

// An answer found on a resized copy of the frame (sx, sy: its width and height over the
// frame's) in the frame's pixels: corners and homography mapped back (pixel centres at
// integers: x = (x' + 0.5) / s - 0.5), the scale relative to the frame.
void toFramePixels(Recognition& r, double sx, double sy, const cv::Mat& frame) {
  const cv::Matx33d back(1 / sx, 0, 0.5 / sx - 0.5, 0, 1 / sy, 0.5 / sy - 0.5, 0, 0, 1);
  const auto map = [&](std::array<cv::Point2f, 4>& corners) {
    for (cv::Point2f& p : corners)
      p = {float(back(0, 0) * p.x + back(0, 2)), float(back(1, 1) * p.y + back(1, 2))};
  };
  if (r.match) {
    map(r.match->corners);
    r.match->homography = back * r.match->homography;
  }
  for (Recognition::Candidate& c : r.candidates) map(c.corners);
  r.frame_width = frame.cols;
  r.frame_height = frame.rows;
  r.scale *= sx;
}

}  // namespace

Recognition Recognizer::run(const cv::Mat& image, const RecognizeOptions& options, double decode_ms) {
  options.check();
  if (int64_t(image.cols) * image.rows > options.max_frame_pixels) {
    // Downscaled to the largest size within the limit, then recognised as a frame of its own.
    const auto t = Clock::now();
    const double s = std::sqrt(double(options.max_frame_pixels) / (double(image.cols) * image.rows));
    const int w = std::max(1, int(image.cols * s)), h = std::max(1, int(image.rows * s));
    cv::Mat smaller;
    cv::resize(image, smaller, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    Recognition r = run(smaller, options, decode_ms + msSince(t));
    toFramePixels(r, double(w) / image.cols, double(h) / image.rows, image);
    return r;
  }
  std::optional<Features> features;  // the full-size frame's, for the Fisher retry
  Recognition r = once(image, options, decode_ms, &features);
  // Voting only: the paper's pipeline (--mode paper) stays the paper's.
  if (r.match || r.mode != RecognitionMode::Voting) return r;
  // Every try's stage times add up in the answer (the same stages in the same order).
  const auto add = [](std::vector<StageTime>& to, const std::vector<StageTime>& from) {
    for (StageTime& s : to)
      for (const StageTime& f : from)
        if (f.label == s.label) s.ms += f.ms;
  };
  for (const RetryStep& step : options.retries()) {
    Recognition next = retryChecked(image, options, step, &features);
    if (next.scale == 0) continue;  // the smaller frame too small
    add(next.times, r.times);
    add(next.device_times, r.device_times);
    if (next.match) return next;
    // Still nothing: the first try's shortlist is the answer, with this try's times too.
    r.times = std::move(next.times);
    r.device_times = std::move(next.device_times);
  }
  return r;
}

Recognition Recognizer::retry(const cv::Mat& image, const RecognizeOptions& options, const RetryStep& step) {
  options.check();
  if (!(step.scale >= 0 && step.scale <= 1))
    throw std::invalid_argument("RetryStep::scale must lie in [0, 1]");
  if (step.fisher && (step.scale != 1 || step.equalise))
    throw std::invalid_argument("a Fisher RetryStep is the full-size frame (scale 1, not equalised)");
  return retryChecked(image, options, step);
}

Recognition Recognizer::retryChecked(const cv::Mat& image, const RecognizeOptions& options,
                                     const RetryStep& step, std::optional<Features>* features) {
  if (step.fisher) {
    RecognizeOptions paper = options;
    paper.mode = RecognitionMode::Paper;
    Recognition r = once(image, paper, 0, features);  // scale 1, not equalised, mode paper
    r.fisher = true;
    return r;
  }
  const int w = int(std::lrint(image.cols * step.scale)), h = int(std::lrint(image.rows * step.scale));
  if (step.scale <= 0 || int64_t(w) * h < options.retry_min_pixels) {
    Recognition none;
    none.scale = 0;
    return none;
  }
  const auto t = Clock::now();
  cv::Mat smaller;
  if (w == image.cols && h == image.rows)
    smaller = image;
  else
    cv::resize(image, smaller, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  if (step.equalise) {
    cv::Mat equalised;
    cv::createCLAHE(2.0, cv::Size(8, 8))->apply(toGray8(smaller), equalised);
    smaller = equalised;
  }
  Recognition second = once(smaller, options, msSince(t));
  toFramePixels(second, double(w) / image.cols, double(h) / image.rows, image);
  second.equalised = step.equalise;
  return second;
}

Recognition Recognizer::once(const cv::Mat& image, const RecognizeOptions& options, double decode_ms,
                             std::optional<Features>* features) {
  const auto start = Clock::now();
  Recognition r;
  r.frame_width = image.cols;
  r.frame_height = image.rows;
  r.times.push_back({"decode", decode_ms});

  auto t = Clock::now();
  std::optional<Features> own;
  std::optional<Features>& kept = features ? *features : own;  // given, or extracted here
  const bool extract = !kept;
  if (extract) kept = extractor_->extract(image);
  const Features& f = *kept;
  r.features = int(f.size());
  r.times.push_back({"sift", msSince(t)});

  // The frame's descriptors as bytes (integers 0..255: exact), for the checked votes and guided
  // matching; made on first use.
  cv::Mat frame_bytes;
  const auto bytes = [&]() -> const cv::Mat& {
    if (frame_bytes.empty() && f.size() > 0) f.descriptors.convertTo(frame_bytes, CV_8U);
    return frame_bytes;
  };

  const Vocabulary* vocabulary = database_->vocabulary();
  const InvertedFile* inverted = database_->invertedFile();
  r.mode = options.mode == RecognitionMode::Voting && vocabulary && inverted ? RecognitionMode::Voting
                                                                             : RecognitionMode::Paper;
  std::vector<size_t> rows;
  if (r.mode == RecognitionMode::Voting) {
    t = Clock::now();
    const int alternatives =
        options.checked_votes ? std::min(options.word_alternatives, vocabulary->branching()) : 1;
    const std::vector<uint32_t> words = vocabulary->quantize(f.descriptors, alternatives);
    r.times.push_back({"encode", msSince(t)});
    t = Clock::now();
    std::vector<VoteHit> hits;
    if (options.checked_votes) {
      if (descriptor_rows_.size() != database_->size()) {
        descriptor_rows_.resize(database_->size());
        for (size_t row = 0; row < descriptor_rows_.size(); ++row)
          descriptor_rows_[row] = database_->descriptors(row).data;
      }
      hits = inverted->searchChecked(
          bytes(), words, options.k, [&](uint32_t row) { return descriptor_rows_[row]; }, options.votes,
          f.keypoints, [&](uint32_t row) { return database_->keypoints(row).data(); });
    } else {
      hits = inverted->search(words, options.k);
    }
    for (const VoteHit& h : hits) {
      rows.push_back(h.row);
      Recognition::Candidate c;
      c.row = h.row;
      c.id = database_->reference(h.row).id;
      c.score = h.score;
      r.candidates.push_back(c);
    }
  } else {
    t = Clock::now();
    const std::vector<float> fv = encoder_->encode(f.descriptors);
    r.times.push_back({"encode", msSince(t)});
    t = Clock::now();
    if (f.size() > 0) {
      const Eigen::Map<const RowMatrixF> query(fv.data(), 1, Eigen::Index(fv.size()));
      const bool exact = int64_t(database_->size()) < options.exact_search_below;
      SearchResult found = exact ? SearchResult{} : lsh_.search(query, options.k);
      // Small indexes, or too few in the query's buckets (a sparse index leaves most buckets
      // empty): exact search, a few ms even at 10k references.
      if (exact || found.row(0, options.k - 1) < 0) {
        if (!exact_) exact_ = std::make_unique<CpuExactSearch>(database_->fisherVectors());
        found = exact_->search(query, options.k);
      }
      for (int j = 0; j < found.k; ++j)
        if (found.row(0, j) >= 0) {
          rows.push_back(size_t(found.row(0, j)));
          Recognition::Candidate c;
          c.row = size_t(found.row(0, j));
          c.id = database_->reference(c.row).id;
          c.distance = found.distance(0, j);
          r.candidates.push_back(c);
        }
    }
  }
  r.times.push_back({"search", msSince(t)});

  // Template matching and RANSAC: the first candidate alone, then (unless it has enough
  // inliers) the frame's descriptors against every other candidate's in one batch.
  double match_ms = 0, ransac_ms = 0;
  double device_match_ms = 0;
  // Candidates short of enough_inliers (or of min_inliers) are borderline: guided matching and
  // the inliers' spread.
  const int borderline_below = std::max(options.min_inliers, options.enough_inliers);
  const bool guided = options.guided_min_inliers > 0 && options.guided_min_inliers < borderline_below;
  const int needed =  // ratio-test matches worth a RANSAC
      guided ? std::min(options.guided_min_inliers, options.min_inliers) : options.min_inliers;
  // RANSAC over matches (queryIdx: frame, trainIdx: reference) -> reference-to-frame
  // homography (empty if none), its inlier mask and count.
  const auto homography = [&](std::span<const Keypoint> ref_keypoints, const std::vector<cv::DMatch>& m,
                              std::vector<uchar>& mask, int& inliers) {
    std::vector<cv::Point2f> from, to;
    for (const cv::DMatch& d : m) {
      from.emplace_back(ref_keypoints[size_t(d.trainIdx)].x, ref_keypoints[size_t(d.trainIdx)].y);
      to.emplace_back(f.keypoints[size_t(d.queryIdx)].x, f.keypoints[size_t(d.queryIdx)].y);
    }
    const cv::Mat H = cv::findHomography(from, to, cv::RANSAC, options.ransac_px, mask, 2000, 0.995);
    inliers = H.empty() ? 0 : cv::countNonZero(mask);
    return H;
  };
  const auto verify = [&](size_t first, size_t last) {
    auto t = Clock::now();
    std::vector<cv::Mat> trains;
    for (size_t c = first; c < last; ++c) trains.push_back(database_->descriptors(rows[c]));
    const std::vector<std::vector<cv::DMatch>> matches =
        matcher_->matchBatch(f.descriptors, trains, MatchOptions{options.ratio});
    match_ms += msSince(t);
    if (context_) device_match_ms += deviceMs(matcher_->lastTimes());
    t = Clock::now();
    for (size_t c = first; c < last; ++c) {
      Recognition::Candidate& cand = r.candidates[c];
      const std::vector<cv::DMatch>& m_c = matches[c - first];
      cand.matches = int(m_c.size());
      if (cand.matches < needed) continue;  // cannot reach the threshold
      const auto ref_keypoints = database_->keypoints(rows[c]);
      const ReferenceInfo& info = database_->reference(rows[c]);
      const auto plausible = [&](const cv::Mat& H) {
        return !options.plausible_views || plausibleView(cv::Matx33d(H), info.width, info.height);
      };
      std::vector<uchar> mask;
      cv::Mat H = homography(ref_keypoints, m_c, mask, cand.inliers);
      if (H.empty()) continue;
      if (!plausible(H)) {  // no photo shows the reference so: not verified
        cand.inliers = 0;
        continue;
      }
      const bool borderline = cand.inliers < borderline_below;
      if (guided && borderline && cand.inliers >= options.guided_min_inliers) {
        for (int round = 0; round < 2; ++round) {
          const std::vector<cv::DMatch> next = guidedMatches(
              f.keypoints, bytes(), ref_keypoints, trains[c - first], cv::Matx33d(H), options.guided);
          if (int(next.size()) <= cand.inliers) break;
          std::vector<uchar> next_mask;
          int inliers = 0;
          const cv::Mat G = homography(ref_keypoints, next, next_mask, inliers);
          if (G.empty() || inliers <= cand.inliers || !plausible(G)) break;
          H = G;
          cand.inliers = inliers;
          cand.guided = true;
        }
      }
      // The spread of the ratio-test matches the final homography keeps (`mask` is RANSAC's over
      // them until guided matching replaces the homography): guided pairs were found by the
      // homography itself, so they are no evidence of where the reference is seen.
      if (borderline && options.min_cells > 0 &&
          inlierCells(m_c,
                      cand.guided ? reprojectionInliers(cv::Matx33d(H), m_c, ref_keypoints, f.keypoints,
                                                        options.ransac_px)
                                  : mask,
                      ref_keypoints, info.width, info.height) < options.min_cells) {
        cand.inliers = 0;  // packed in a few cells (a shared word, shape or photo): not verified
        continue;
      }
      // Corners of the reference's pixel area (pixel centres at integers: -0.5 .. w - 0.5).
      const std::vector<cv::Point2f> corners = {{-0.5f, -0.5f},
                                                {float(info.width) - 0.5f, -0.5f},
                                                {float(info.width) - 0.5f, float(info.height) - 0.5f},
                                                {-0.5f, float(info.height) - 0.5f}};
      std::vector<cv::Point2f> projected;
      cv::perspectiveTransform(corners, projected, H);
      for (int i = 0; i < 4; ++i) cand.corners[size_t(i)] = projected[size_t(i)];
      if (cand.inliers < options.min_inliers || (r.match && cand.inliers <= r.match->inliers)) continue;
      Recognition::Match m;
      m.row = rows[c];
      m.id = info.id;
      m.name = info.name;
      m.width = info.width;
      m.height = info.height;
      m.metadata = info.metadata;
      m.inliers = cand.inliers;
      m.homography = cv::Matx33d(H);
      m.corners = cand.corners;
      r.match = m;
    }
    ransac_ms += msSince(t);
  };
  if (!rows.empty()) {
    verify(0, 1);
    const bool enough = options.enough_inliers > 0 && r.match && r.match->inliers >= options.enough_inliers;
    if (!enough && rows.size() > 1) verify(1, rows.size());
  }
  r.times.push_back({"match", match_ms});
  r.times.push_back({"ransac", ransac_ms});
  r.times.push_back({"total", decode_ms + msSince(start)});
  if (context_) {
    r.device_times = {{"sift", extract ? deviceMs(extractor_->lastTimes()) : 0.0}};
    if (r.mode == RecognitionMode::Paper)
      r.device_times.push_back({"encode", deviceMs(encoder_->lastTimes())});
    if (!rows.empty()) r.device_times.push_back({"match", device_match_ms});
  }
  return r;
}

}  // namespace jaguar
