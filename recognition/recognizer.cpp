#include "recognition/recognizer.hpp"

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
#include "recognition/frame_decode.hpp"

namespace jaguar {
namespace {

using Clock = std::chrono::steady_clock;

}  // namespace

double Recognizer::deviceMs(const std::vector<StageTime>& times) {
  double ms = 0;
  for (const StageTime& t : times)
    if (t.label.find("host clock") == std::string::npos) ms += t.ms;
  return ms;
}

const char* modeName(RecognitionMode mode) { return mode == RecognitionMode::Paper ? "paper" : "voting"; }

RecognitionMode parseMode(const std::string& name) {
  if (name == "paper") return RecognitionMode::Paper;
  if (name == "voting") return RecognitionMode::Voting;
  throw std::invalid_argument("mode must be paper or voting, got \"" + name + "\"");
}

int parseObjects(const std::string& text) {
  if (text == "all") return 0;
  size_t used = 0;
  int n = -1;
  try {
    n = std::stoi(text, &used);
  } catch (const std::exception&) {
  }
  if (used != text.size() || n < 1 || n > RecognizeOptions::kMaxObjects)
    throw std::invalid_argument("objects must be all or a count from 1 to " +
                                std::to_string(RecognizeOptions::kMaxObjects) + ", got \"" + text + "\"");
  return n;
}

void ShortlistOptions::check() const {
  if (k < 1 || k > 100) throw std::invalid_argument("ShortlistOptions::k must lie in [1, 100]");
  if (word_alternatives < 1) throw std::invalid_argument("ShortlistOptions::word_alternatives must be >= 1");
  votes.check();
  if (exact_search_below < 0)
    throw std::invalid_argument("ShortlistOptions::exact_search_below must be >= 0");
}

void VerifyOptions::check() const {
  if (min_inliers < 4)
    throw std::invalid_argument("VerifyOptions::min_inliers must be at least 4 (a homography)");
  MatchOptions{ratio}.check();
  if (!(ransac_px > 0)) throw std::invalid_argument("VerifyOptions::ransac_px must be positive");
  if (guided_min_inliers < 0 || (guided_min_inliers > 0 && guided_min_inliers < 4))
    throw std::invalid_argument("VerifyOptions::guided_min_inliers must be 0 (off) or at least 4");
  guided.check();
  if (min_cells < 0 || min_cells > 16)
    throw std::invalid_argument("VerifyOptions::min_cells must lie in [0, 16]");
  if (enough_inliers < 0) throw std::invalid_argument("VerifyOptions::enough_inliers must be >= 0");
  if (!(min_vote_score >= 0)) throw std::invalid_argument("VerifyOptions::min_vote_score must be >= 0");
}

void RetryOptions::check() const {
  if (!(scale >= 0 && scale < 1)) throw std::invalid_argument("RetryOptions::scale must lie in [0, 1)");
  for (double s : equalised_scales)
    if (!(s > 0 && s <= 1)) throw std::invalid_argument("RetryOptions::equalised_scales must lie in (0, 1]");
  if (min_pixels < 256) throw std::invalid_argument("RetryOptions::min_pixels must be >= 256");
}

std::vector<RetryStep> RetryOptions::steps() const {
  std::vector<RetryStep> out;
  if (scale > 0) out.push_back({scale, false});
  for (double s : equalised_scales) out.push_back({s, true});
  if (fisher) out.push_back({1, false, true});
  return out;
}

void RecognizeOptions::check() const {
  shortlist.check();
  verify.check();
  retry.check();
  if (max_frame_pixels < 4096)
    throw std::invalid_argument("RecognizeOptions::max_frame_pixels must be at least 4096");
  if (objects < 0 || objects > kMaxObjects)
    throw std::invalid_argument("RecognizeOptions::objects must lie in 0 (all) .. " +
                                std::to_string(kMaxObjects));
  if (object_tiles < 0 || object_tiles == 1 || object_tiles > 4)
    throw std::invalid_argument("RecognizeOptions::object_tiles must be 0 (off) or 2 .. 4");
  if (!(object_tile_zoom >= 1 && object_tile_zoom <= 3))
    throw std::invalid_argument("RecognizeOptions::object_tile_zoom must lie in [1, 3]");
}

RecognizeOptions RecognizeOptions::withoutRetries() const {
  RecognizeOptions o = *this;
  o.retry.scale = 0;
  o.retry.equalised_scales.clear();
  o.retry.fisher = false;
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
    spatial_ = std::make_unique<VulkanHomographyRansac>(*context);
  } else {
    extractor_ = std::make_unique<OpenCvSift>(model.features.sift);
    encoder_ = std::make_unique<CpuFisherEncoder>(model);
    matcher_ = std::make_unique<CpuMatcher>();
    spatial_ = std::make_unique<CpuHomographyRansac>();
  }
  requireCompatible(model.features, FeatureSettings::of(*extractor_), policy);
  copyToDevice();
}

void Recognizer::copyToDevice() {
  const Vocabulary* v = database_->vocabulary();
  if (!context_ || !v || !VulkanVocabulary::fits(context_->device(), *v))
    device_vocabulary_.reset();
  else if (!device_vocabulary_ || device_vocabulary_->source() != v->centres().data())
    device_vocabulary_ = std::make_unique<VulkanVocabulary>(*context_, *v);
  if (!context_ || !VulkanCheckedVotes::fits(context_->device(), *database_))
    device_votes_.reset();
  else if (!device_votes_ || device_votes_->source() != database_)
    device_votes_ = std::make_unique<VulkanCheckedVotes>(*context_, *database_);
}

Recognizer::~Recognizer() = default;

void Recognizer::setDatabase(const ReferenceDatabase& database) {
  if (database.model().serialize() != database_->model().serialize())
    throw std::invalid_argument(
        "Recognizer::setDatabase: the new references use another encoding model; make a new recognizer");
  lsh_ = LshIndex::borrow(database.lshBytes(), database.fisherVectors());
  exact_.reset();
  descriptor_rows_.clear();
  signature_rows_.clear();
  database_ = &database;
  copyToDevice();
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
  const int sizes = sift ? int(sift->warmUpSizes(options.max_frame_pixels, kMinFrameSide).size()) : 0;
  const int mine = sizes > part ? (sizes - part + parts - 1) / parts : 0;
  // The recognition: one share's (the kernels are the context's), or every share's on the CPU.
  const bool recognition = part == 0 || !sift;
  const int total = mine + (recognition ? 1 : 0);
  if (sift)
    sift->warmUp(options.max_frame_pixels, kMinFrameSide, part, parts, [&](int done, int) {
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
  o.shortlist.mode = RecognitionMode::Paper;
  recognize(frame, o);
  // Voting's device stages too (the words, the checked votes, the spatial re-ranking), each
  // dispatched once: a CPU driver (lavapipe) makes a kernel's code at its first dispatch, which
  // would otherwise be the first request's.
  o.shortlist.mode = RecognitionMode::Voting;
  recognize(frame, o);
  PointPairSets pairs;
  std::vector<PointPair> square;
  for (int i = 0; i < 8; ++i)
    square.push_back({float(i % 3) * 40, float(i / 3) * 40, float(i % 3) * 40 + 5, float(i / 3) * 40});
  pairs.add(square);
  spatial_->bestInliers(pairs, {});
  if (progress) progress(total, total);
}

Recognition Recognizer::recognize(std::span<const uint8_t> encoded, const RecognizeOptions& options) {
  options.check();
  const auto t0 = Clock::now();
  if (encoded.empty()) throw std::invalid_argument("empty image");
  const DecodedFrame d = decodeFrame(encoded, options.max_frame_pixels);
  if (d.reduction == 1) return run(d.image, options, msSince(t0));
  return downscaled(d.image, d.frame, options, msSince(t0));
}

Recognition Recognizer::recognize(const cv::Mat& image, const RecognizeOptions& options) {
  return run(image, options, 0);
}

namespace {

// Every try's stage times add up in an answer (the same stages in the same order).
void addTimes(std::vector<StageTime>& to, const std::vector<StageTime>& from) {
  for (StageTime& s : to)
    for (const StageTime& f : from)
      if (f.label == s.label) s.ms += f.ms;
}

// The centre of an outline (a reference's corners in the frame).
cv::Point2f centreOf(const std::array<cv::Point2f, 4>& outline) {
  return (outline[0] + outline[1] + outline[2] + outline[3]) * 0.25f;
}

// An object's outline grown by a twentieth of its size about its centre: the features on its
// border go with it.
std::vector<cv::Point2f> grownOutline(const std::array<cv::Point2f, 4>& outline) {
  const cv::Point2f centre = centreOf(outline);
  std::vector<cv::Point2f> grown;
  for (const cv::Point2f& p : outline) grown.push_back(centre + (p - centre) * 1.05f);
  return grown;
}

// The features whose keypoints lie outside every one of `regions`.
Features featuresOutside(const Features& f, const std::vector<std::vector<cv::Point2f>>& regions) {
  Features out;
  out.image_width = f.image_width;
  out.image_height = f.image_height;
  std::vector<int> kept;
  for (size_t i = 0; i < f.keypoints.size(); ++i) {
    const cv::Point2f p(f.keypoints[i].x, f.keypoints[i].y);
    if (std::any_of(regions.begin(), regions.end(),
                    [&](const auto& region) { return cv::pointPolygonTest(region, p, false) >= 0; }))
      continue;
    out.keypoints.push_back(f.keypoints[i]);
    kept.push_back(int(i));
  }
  out.descriptors.create(int(kept.size()), f.descriptors.cols, f.descriptors.type());
  for (size_t i = 0; i < kept.size(); ++i) f.descriptors.row(kept[i]).copyTo(out.descriptors.row(int(i)));
  return out;
}

// From a copy of the frame resized by sx, sy (its width and height over the frame's) back to
// the frame's pixels (pixel centres at integers: x = (x' + 0.5) / s - 0.5).
cv::Matx33d fromResized(double sx, double sy) {
  return {1 / sx, 0, 0.5 / sx - 0.5, 0, 1 / sy, 0.5 / sy - 0.5, 0, 0, 1};
}

// An answer found on a copy of the frame (resized, cropped) in the frame's pixels: `back`, an
// affine map from the copy's pixels to the frame's, applied to corners and homographies.
void mapToFrame(Recognition& r, const cv::Matx33d& back, cv::Size frame) {
  const auto map = [&](std::array<cv::Point2f, 4>& corners) {
    for (cv::Point2f& p : corners)
      p = {float(back(0, 0) * p.x + back(0, 1) * p.y + back(0, 2)),
           float(back(1, 0) * p.x + back(1, 1) * p.y + back(1, 2))};
  };
  if (r.match) {
    map(r.match->corners);
    r.match->homography = back * r.match->homography;
  }
  for (Recognition::Match& m : r.others) {
    map(m.corners);
    m.homography = back * m.homography;
  }
  for (Recognition::Candidate& c : r.candidates) map(c.corners);
  r.frame_width = frame.width;
  r.frame_height = frame.height;
}

// An answer found on a resized copy of the frame in the frame's pixels, the scale relative to
// the frame.
void toFramePixels(Recognition& r, double sx, double sy, cv::Size frame) {
  mapToFrame(r, fromResized(sx, sy), frame);
  r.scale *= sx;
}

std::string sizeText(cv::Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

void checkFrameSides(cv::Size frame) {
  if (std::min(frame.width, frame.height) < kMinFrameSide)
    throw std::invalid_argument("the frame is " + sizeText(frame) + "; recognition needs at least " +
                                std::to_string(kMinFrameSide) + " pixels a side");
}

}  // namespace

Recognition Recognizer::run(const cv::Mat& image, const RecognizeOptions& options, double decode_ms) {
  options.check();
  checkFrameSides(image.size());
  if (int64_t(image.cols) * image.rows > options.max_frame_pixels)
    return downscaled(image, image.size(), options, decode_ms);
  // The first try's features serve the Fisher retry too: extracted once.
  const auto t = Clock::now();
  const Features features = extractor_->extract(image);
  Recognition r = attempt(features, image.size(), options, decode_ms, msSince(t), true);
  // Voting only: the paper's pipeline (--mode paper) stays the paper's.
  if (r.match || r.mode != RecognitionMode::Voting) {
    findOthers(image, features, options, r);
    return r;
  }
  const std::vector<Recognition::Candidate>& first_try = r.candidates;  // the retries keep them
  for (const RetryStep& step : options.retry.steps()) {
    Recognition next =
        step.fisher ? fisherRetry(features, image, options, first_try) : scaledRetry(image, options, step);
    if (next.scale == 0) continue;  // the smaller frame too small
    addTimes(next.times, r.times);
    addTimes(next.device_times, r.device_times);
    if (next.match) {
      next.retried = true;
      findOthers(image, features, options, next);
      return next;
    }
    // Still nothing: the first try's shortlist is the answer, with this try's times too.
    r.times = std::move(next.times);
    r.device_times = std::move(next.device_times);
  }
  return r;
}

Recognition Recognizer::downscaled(const cv::Mat& image, cv::Size frame, const RecognizeOptions& options,
                                   double decode_ms) {
  // The largest size within the limit, recognised as a frame of its own.
  checkFrameSides(frame);
  const auto t = Clock::now();
  const double s = std::sqrt(double(options.max_frame_pixels) / (double(frame.width) * frame.height));
  const int w = std::max(1, int(frame.width * s)), h = std::max(1, int(frame.height * s));
  if (std::min(w, h) < kMinFrameSide)
    throw std::invalid_argument(
        "the frame is " + sizeText(frame) + ": downscaled to " + std::to_string(options.max_frame_pixels) +
        " pixels it would be narrower than " + std::to_string(kMinFrameSide) + " pixels");
  cv::Mat smaller;
  if (w == image.cols && h == image.rows)
    smaller = image;
  else
    cv::resize(image, smaller, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  Recognition r = run(smaller, options, decode_ms + msSince(t));
  toFramePixels(r, double(w) / frame.width, double(h) / frame.height, frame);
  return r;
}

void Recognizer::findOthers(const cv::Mat& image, const Features& features, const RecognizeOptions& options,
                            Recognition& r) {
  if (options.objects == 1 || !r.match) return;
  // Fewer features than this cannot hold min_inliers of a further object worth a try.
  const size_t least = size_t(std::max(2 * options.verify.min_inliers, 16));
  const size_t most = size_t(options.objects == 0 ? RecognizeOptions::kMaxObjects : options.objects);
  // The found objects' outlines, grown (grownOutline): their features are claimed.
  std::vector<std::vector<cv::Point2f>> claimed = {grownOutline(r.match->corners)};
  std::vector<std::array<cv::Point2f, 4>> found = {r.match->corners};
  const RecognizeOptions once = options.withoutRetries();
  while (1 + r.others.size() < most) {
    const Features rest = featuresOutside(features, claimed);
    if (rest.size() < least) break;
    Recognition next = attempt(rest, image.size(), once, 0, 0, false);
    addTimes(r.times, next.times);
    addTimes(r.device_times, next.device_times);
    if (!next.match && r.mode == RecognitionMode::Voting) {
      // The frame again with the claimed outlines greyed out, so that no feature of theirs is
      // claimed twice and SIFT's feature budget goes to the rest: at full size, then as the
      // retries (downscaled, equalised).
      cv::Mat masked = image.clone();
      for (const auto& region : claimed) {
        std::vector<cv::Point> polygon;
        for (const cv::Point2f& p : region)
          polygon.emplace_back(int(std::lround(p.x)), int(std::lround(p.y)));
        cv::fillConvexPoly(masked, polygon, cv::Scalar::all(128), cv::LINE_AA);
      }
      std::vector<RetryStep> steps = {{1.0, false}};
      for (const RetryStep& step : options.retry.steps())
        if (!step.fisher) steps.push_back(step);  // the Fisher shortlist needs the whole frame's features
      for (const RetryStep& step : steps) {
        Recognition retried = scaledRetry(masked, options, step);
        if (retried.scale == 0) continue;
        addTimes(r.times, retried.times);
        addTimes(r.device_times, retried.device_times);
        if (retried.match) {
          next = std::move(retried);
          break;
        }
      }
      if (!next.match && options.object_tiles > 0) next = tiled(masked, options, r);
    }
    if (!next.match) break;
    // An object whose centre lies in one found before is that one's leftovers, not another.
    const cv::Point2f centre = centreOf(next.match->corners);
    if (std::any_of(found.begin(), found.end(), [&](const auto& o) {
          return cv::pointPolygonTest(std::vector<cv::Point2f>(o.begin(), o.end()), centre, false) >= 0;
        }))
      break;
    claimed.push_back(grownOutline(next.match->corners));
    found.push_back(next.match->corners);
    r.others.push_back(*next.match);
  }
}

Recognition Recognizer::tiled(const cv::Mat& masked, const RecognizeOptions& options, Recognition& r) {
  const int n = options.object_tiles;
  const double zoom = options.object_tile_zoom;
  const int tw = int(masked.cols * 1.2 / n), th = int(masked.rows * 1.2 / n);
  const RecognizeOptions once = options.withoutRetries();
  for (int ty = 0; ty < n; ++ty)
    for (int tx = 0; tx < n; ++tx) {
      const cv::Rect tile(tx * (masked.cols - tw) / (n - 1), ty * (masked.rows - th) / (n - 1), tw, th);
      const auto t = Clock::now();
      cv::Mat crop;
      cv::resize(masked(tile), crop, cv::Size(), zoom, zoom, zoom == 1 ? cv::INTER_NEAREST : cv::INTER_CUBIC);
      if (std::min(crop.cols, crop.rows) < kMinFrameSide) continue;
      const double prepare_ms = msSince(t);
      const auto t_sift = Clock::now();
      const Features features = extractor_->extract(crop);
      Recognition tried = attempt(features, crop.size(), once, prepare_ms, msSince(t_sift), true);
      const cv::Matx33d from_tile(1, 0, tile.x, 0, 1, tile.y, 0, 0, 1);
      mapToFrame(tried, from_tile * fromResized(zoom, zoom), masked.size());
      addTimes(r.times, tried.times);
      addTimes(r.device_times, tried.device_times);
      if (tried.match) return tried;
    }
  return {};
}

Recognition Recognizer::retry(const cv::Mat& image, const RecognizeOptions& options, const RetryStep& step) {
  options.check();
  if (!(step.scale >= 0 && step.scale <= 1))
    throw std::invalid_argument("RetryStep::scale must lie in [0, 1]");
  if (step.fisher && (step.scale != 1 || step.equalise))
    throw std::invalid_argument("a Fisher RetryStep is the full-size frame (scale 1, not equalised)");
  if (!step.fisher) return scaledRetry(image, options, step);
  const auto t = Clock::now();
  const Features features = extractor_->extract(image);
  RecognizeOptions paper = options;
  paper.shortlist.mode = RecognitionMode::Paper;
  Recognition r = attempt(features, image.size(), paper, 0, msSince(t), true);
  r.fisher = true;
  return r;
}

Recognition Recognizer::fisherRetry(const Features& features, const cv::Mat& image,
                                    const RecognizeOptions& options,
                                    const std::vector<Recognition::Candidate>& first_try) {
  RecognizeOptions paper = options;
  paper.shortlist.mode = RecognitionMode::Paper;
  Recognition r = attempt(features, image.size(), paper, 0, 0, false, &first_try);  // scale 1, not equalised
  r.fisher = true;
  return r;
}

Recognition Recognizer::scaledRetry(const cv::Mat& image, const RecognizeOptions& options,
                                    const RetryStep& step) {
  const int w = int(std::lrint(image.cols * step.scale)), h = int(std::lrint(image.rows * step.scale));
  if (step.scale <= 0 || int64_t(w) * h < options.retry.min_pixels) {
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
  const double prepare_ms = msSince(t);
  const auto t_sift = Clock::now();
  const Features features = extractor_->extract(smaller);
  Recognition second = attempt(features, smaller.size(), options, prepare_ms, msSince(t_sift), true);
  toFramePixels(second, double(w) / image.cols, double(h) / image.rows, image.size());
  second.equalised = step.equalise;
  return second;
}

Recognition Recognizer::attempt(const Features& f, cv::Size frame, const RecognizeOptions& options,
                                double decode_ms, double sift_ms, bool extracted,
                                const std::vector<Recognition::Candidate>* verified) {
  const auto start = Clock::now();
  Recognition r;
  r.frame_width = frame.width;
  r.frame_height = frame.height;
  r.times.push_back({"decode", decode_ms});
  r.features = int(f.size());
  r.times.push_back({"sift", sift_ms});
  FrameBytes bytes(f);
  std::vector<CheckedVote> votes;
  const std::vector<size_t> rows = shortlist(f, bytes, options.shortlist, r, votes);
  // The first candidate by its checked votes as matches (RANSAC, accepted with enough
  // inliers); else template matching and RANSAC: the first candidate alone, then (unless it
  // has enough inliers) the frame's descriptors against every other candidate's in one batch.
  VerifyTimes spent;
  if (!rows.empty()) {
    VerifyOptions v = options.verify;
    // The floor is for the scores of votes checked by signatures (not the Fisher shortlist's).
    if (r.mode != RecognitionMode::Voting || !votesBySignatures(options.shortlist)) v.min_vote_score = 0;
    bool enough = acceptedByVotes(f, bytes, rows, votes, v, r, spent);
    if (!enough) verifyCandidates(f, bytes, rows, 0, 1, v, r, spent, verified);
    enough = enough || (v.enough_inliers > 0 && r.match && r.match->inliers >= v.enough_inliers);
    if (!enough && rows.size() > 1) verifyCandidates(f, bytes, rows, 1, rows.size(), v, r, spent, verified);
  }
  r.times.push_back({"match", spent.match_ms});
  r.times.push_back({"ransac", spent.ransac_ms});
  r.times.push_back({"total", decode_ms + sift_ms + msSince(start)});
  if (context_) {
    r.device_times = {{"sift", extracted ? deviceMs(extractor_->lastTimes()) : 0.0}};
    if (r.mode == RecognitionMode::Paper) {
      r.device_times.push_back({"encode", deviceMs(encoder_->lastTimes())});
    } else {
      if (device_vocabulary_) r.device_times.push_back({"encode", deviceMs(device_vocabulary_->lastTimes())});
      r.device_times.push_back({"search", votes_device_ms_ + deviceMs(spatial_->lastTimes())});
    }
    if (!rows.empty()) r.device_times.push_back({"match", spent.device_match_ms});
  }
  return r;
}

}  // namespace jaguar
