// Recognizer's verification step: a shortlist's candidates by 2-NN matching with the ratio
// test and RANSAC, then the checks of pipeline/verification.hpp; the best verified one is the
// answer. Before that, the first candidate may be accepted on its checked votes alone.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>

#include "pipeline/image_geometry.hpp"
#include "recognition/recognizer.hpp"

namespace jaguar {
namespace {

// RANSAC's iterations when `useful` inliers is the fewest that can change the outcome: enough
// that a model with that many among n matches is drawn with RANSAC's own confidence (the
// number OpenCV stops at once it has such a model), at most `most`. OpenCV draws the same
// samples in the same order whatever the limit, so the answer differs from `most` iterations'
// only where a useful model would have been found after this many: the case the confidence
// leaves out.
int ransacIterations(int useful, size_t n, double confidence, int most) {
  if (n == 0 || size_t(useful) >= n) return 1;
  const double all_inliers = std::pow(double(useful) / double(n), 4);  // a sample of 4 matches
  const double needed = std::ceil(std::log(1 - confidence) / std::log1p(-all_inliers));
  return needed >= double(most) ? most : std::max(1, int(needed));
}

// RANSAC over matches (queryIdx: frame, trainIdx: reference) -> reference-to-frame homography
// (empty if none), its inlier mask and count. Fewer than `useful` inliers change nothing, so
// RANSAC stops where a model with that many would have been found (ransacIterations).
// OpenCV's USAC (LO-RANSAC with SPRT): its sequential test drops a bad hypothesis after a few
// matches, where classic RANSAC scored every match of every hypothesis (docs/accuracy.md:
// the answers it changed).
cv::Mat fitHomography(std::span<const Keypoint> reference, std::span<const Keypoint> frame,
                      const std::vector<cv::DMatch>& matches, double ransac_px, int useful,
                      std::vector<uchar>& mask, int& inliers) {
  std::vector<cv::Point2f> from, to;
  for (const cv::DMatch& d : matches) {
    from.emplace_back(reference[size_t(d.trainIdx)].x, reference[size_t(d.trainIdx)].y);
    to.emplace_back(frame[size_t(d.queryIdx)].x, frame[size_t(d.queryIdx)].y);
  }
  constexpr double kConfidence = 0.995;
  const cv::Mat H =
      cv::findHomography(from, to, cv::USAC_DEFAULT, ransac_px, mask,
                         ransacIterations(useful, matches.size(), kConfidence, 2000), kConfidence);
  inliers = H.empty() ? 0 : cv::countNonZero(mask);
  return H;
}

// Guided matching (recognition/verification.hpp) near H's projections, twice at most: a
// round's refit replaces H, `inliers` and `pairs` (its inliers, and the guided pairs it was fitted
// to) where it is plausible and has more inliers than `inliers`; RANSAC seeks at least `useful`
// of them. A round reaching `stop_at` inliers ends it. Returns whether H was replaced.
template <typename Plausible>
bool guidedRefit(std::span<const Keypoint> frame, const cv::Mat& frame_descriptors,
                 std::span<const Keypoint> reference, const cv::Mat& reference_descriptors,
                 const VerifyOptions& options, const Plausible& plausible, int useful, int stop_at,
                 cv::Mat& H, int& inliers, int& pairs) {
  bool refitted = false;
  for (int round = 0; round < 2 && inliers < stop_at; ++round) {
    const std::vector<cv::DMatch> near = guidedMatches(frame, frame_descriptors, reference,
                                                       reference_descriptors, cv::Matx33d(H), options.guided);
    if (near.size() < 4 || int(near.size()) <= inliers) break;  // no homography with more inliers
    std::vector<uchar> mask;
    int n = 0;
    const cv::Mat G =
        fitHomography(reference, frame, near, options.ransac_px, std::max(useful, inliers + 1), mask, n);
    if (G.empty() || n <= inliers || !plausible(G)) break;
    H = G;
    inliers = n;
    pairs = int(near.size());
    refitted = true;
  }
  return refitted;
}

// The reference's corners through H, in frame pixels.
std::array<cv::Point2f, 4> projectedCorners(const ReferenceInfo& info, const cv::Mat& H) {
  const auto corners = pixelCorners(cv::Size(info.width, info.height));
  std::vector<cv::Point2f> projected;
  cv::perspectiveTransform(std::vector<cv::Point2f>(corners.begin(), corners.end()), projected, H);
  return {projected[0], projected[1], projected[2], projected[3]};
}

// The answer that candidate `cand` (of database row `row`) gives.
Recognition::Match matchOf(size_t row, const ReferenceInfo& info, const Recognition::Candidate& cand,
                           const cv::Mat& H) {
  Recognition::Match m;
  m.row = row;
  m.id = info.id;
  m.name = info.name;
  m.width = info.width;
  m.height = info.height;
  m.metadata = info.metadata;
  m.inliers = cand.inliers;
  m.homography = cv::Matx33d(H);
  m.corners = cand.corners;
  return m;
}

}  // namespace

bool Recognizer::acceptedByVotes(const Features& f, FrameBytes& bytes, const std::vector<size_t>& rows,
                                 const std::vector<CheckedVote>& votes, const VerifyOptions& options,
                                 Recognition& r, VerifyTimes& spent) {
  if (!options.vote_matches || options.enough_inliers <= 0 || r.mode != RecognitionMode::Voting ||
      rows.empty() || votes.empty() || r.candidates[0].score < options.min_vote_score)
    return false;
  // Inliers that accept a candidate without second-guessing it (not borderline), and the
  // fewest among the votes' pairs worth a homography to seek them near (as 2-NN's guided
  // matching starts from).
  const int enough = std::max(options.min_inliers, options.enough_inliers);
  const int start = options.guided_min_inliers > 0 ? std::min(options.guided_min_inliers, enough) : enough;
  auto t = Clock::now();
  std::vector<cv::DMatch> matches;  // the frame features that voted for the first candidate
  for (const CheckedVote& v : votes)
    if (v.row == rows[0]) matches.emplace_back(int(v.query), int(v.feature), 1.0f / v.value);
  spent.match_ms += msSince(t);
  if (int(matches.size()) < start) return false;
  t = Clock::now();
  const auto ref_keypoints = database_->keypoints(rows[0]);
  const ReferenceInfo& info = database_->reference(rows[0]);
  const auto plausible = [&](const cv::Mat& h) {
    return !options.plausible_views || plausibleView(cv::Matx33d(h), info.width, info.height);
  };
  std::vector<uchar> mask;
  int inliers = 0;
  cv::Mat H = fitHomography(ref_keypoints, f.keypoints, matches, options.ransac_px, start, mask, inliers);
  if (H.empty() || inliers < start || !plausible(H)) {
    spent.ransac_ms += msSince(t);
    return false;
  }
  // A word holds few of a reference's features, so a view's true pairs are mostly among other
  // words: the votes give a homography, and the pairs near its projections whose descriptors
  // agree (guided matching, twice) confirm it and give the corners (a vote's pair need not be
  // the same point, and corners from the votes' pairs alone lie several pixels off).
  // Where the votes alone had enough inliers, one round that keeps enough ends it.
  int near_inliers = 0, near_matches = 0;
  guidedRefit(f.keypoints, bytes.get(), ref_keypoints, database_->descriptors(rows[0]), options, plausible,
              enough, inliers >= enough ? enough : std::numeric_limits<int>::max(), H, near_inliers,
              near_matches);
  const bool accepted = near_inliers >= enough;
  if (accepted) {
    Recognition::Candidate& cand = r.candidates[0];
    cand.matches = near_matches;
    cand.inliers = near_inliers;
    cand.guided = true;
    cand.by_votes = true;
    cand.corners = projectedCorners(info, H);
    r.match = matchOf(rows[0], info, cand, H);
  }
  spent.ransac_ms += msSince(t);
  return accepted;
}

void Recognizer::verifyCandidates(const Features& f, FrameBytes& bytes, const std::vector<size_t>& rows,
                                  size_t first, size_t last, const VerifyOptions& options, Recognition& r,
                                  VerifyTimes& spent, const std::vector<Recognition::Candidate>* verified) {
  // Candidates short of enough_inliers (or of min_inliers) are borderline: guided matching and
  // the inliers' spread.
  const int borderline_below = std::max(options.min_inliers, options.enough_inliers);
  const bool guided = options.guided_min_inliers > 0 && options.guided_min_inliers < borderline_below;
  const int needed =  // ratio-test matches worth a RANSAC
      guided ? std::min(options.guided_min_inliers, options.min_inliers) : options.min_inliers;
  auto t = Clock::now();
  // The candidates to match: those not verified before (their results are copied).
  const auto verifiedBefore = [&](size_t row) -> const Recognition::Candidate* {
    if (verified)
      for (const Recognition::Candidate& k : *verified)
        if (k.row == row) return &k;
    return nullptr;
  };
  std::vector<size_t> todo;
  for (size_t c = first; c < last; ++c) {
    if (r.candidates[c].score < options.min_vote_score) continue;
    if (const Recognition::Candidate* known = verifiedBefore(rows[c])) {
      Recognition::Candidate& cand = r.candidates[c];
      cand.matches = known->matches;
      cand.inliers = known->inliers;
      cand.guided = known->guided;
      cand.corners = known->corners;
    } else {
      todo.push_back(c);
    }
  }
  if (todo.empty()) return;
  std::vector<cv::Mat> trains;
  for (size_t c : todo) trains.push_back(database_->descriptors(rows[c]));
  const std::vector<std::vector<cv::DMatch>> matches =
      matcher_->matchBatch(f.descriptors, trains, MatchOptions{options.ratio});
  spent.match_ms += msSince(t);
  if (context_) spent.device_match_ms += deviceMs(matcher_->lastTimes());
  t = Clock::now();
  for (size_t k = 0; k < todo.size(); ++k) {
    const size_t c = todo[k];
    Recognition::Candidate& cand = r.candidates[c];
    const std::vector<cv::DMatch>& m_c = matches[k];
    cand.matches = int(m_c.size());
    if (cand.matches < needed) continue;  // cannot reach the threshold
    const auto ref_keypoints = database_->keypoints(rows[c]);
    const ReferenceInfo& info = database_->reference(rows[c]);
    const auto plausible = [&](const cv::Mat& H) {
      return !options.plausible_views || plausibleView(cv::Matx33d(H), info.width, info.height);
    };
    std::vector<uchar> mask;
    cv::Mat H = fitHomography(ref_keypoints, f.keypoints, m_c, options.ransac_px, needed, mask, cand.inliers);
    if (H.empty()) continue;
    if (!plausible(H)) {  // no photo shows the reference so: not verified
      cand.inliers = 0;
      continue;
    }
    const bool borderline = cand.inliers < borderline_below;
    if (guided && borderline && cand.inliers >= options.guided_min_inliers) {
      int pairs = 0;  // the ratio-test matches stay the candidate's `matches`
      if (guidedRefit(f.keypoints, bytes.get(), ref_keypoints, trains[k], options, plausible, 0,
                      std::numeric_limits<int>::max(), H, cand.inliers, pairs))
        cand.guided = true;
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
    cand.corners = projectedCorners(info, H);
    if (cand.inliers < options.min_inliers || (r.match && cand.inliers <= r.match->inliers)) continue;
    r.match = matchOf(rows[c], info, cand, H);
  }
  spent.ransac_ms += msSince(t);
}

}  // namespace jaguar
