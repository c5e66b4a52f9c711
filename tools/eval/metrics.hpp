// Recognition accuracy from per-query results (jaguar-eval; the paper's Figures 4 and 5).
#pragma once

#include <array>
#include <limits>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace jaguar::eval {

/// One verified shortlist entry of a query, in shortlist order.
struct CandidateResult {
  std::string id;
  int inliers = 0;
  std::array<cv::Point2f, 4> corners{};  ///< meaningful when inliers > 0
  bool by_votes = false;                 ///< accepted on its votes, without 2-NN matching
};

struct QueryResult {
  std::string truth;  ///< the index id the query shows; empty: none (not in the index)
  std::optional<std::array<cv::Point2d, 4>> true_corners;  ///< at the evaluated resolution
  std::vector<CandidateResult> candidates;                 ///< the shortlist for the largest K
  /// RecognizeOptions::retries: each retry's shortlist, in order (corners in this frame's
  /// pixels), taken when the first k candidates and those of the retries before give no
  /// answer. Empty: no retry.
  std::vector<std::vector<CandidateResult>> retries;
};

/// The answer with shortlist length k: among the first k candidates, the one with the most
/// inliers, at least `min_inliers` (the first on a tie), as Recognizer answers with k; none when
/// no candidate qualifies.
std::optional<size_t> answer(const QueryResult& q, int k, int min_inliers);
/// answer(), then (none there) the same among the first k of each of q.retries in turn: the
/// candidate answered, or null, as Recognizer answers with its retries.
const CandidateResult* answered(const QueryResult& q, int k, int min_inliers);

/// Mean distance (px) between the four corners of `a` and `b`.
double cornerError(const std::array<cv::Point2f, 4>& a, const std::array<cv::Point2d, 4>& b);

struct Summary {
  int queries = 0;                    ///< all
  int in_index = 0;                   ///< queries whose reference is in the index
  int none = 0;                       ///< queries of objects not in the index
  int correct = 0;                    ///< in-index queries answered with their reference
  int accepted = 0;                   ///< queries answered with any reference
  int accepted_correct = 0;           ///< of those, the right one
  int none_rejected = 0;              ///< none queries answered with no match
  int shortlisted = 0;                ///< in-index queries whose reference is among the first k
  std::vector<double> corner_errors;  ///< of correct answers with known corners
  double accuracy() const { return in_index ? double(correct) / in_index : 0; }
  /// 1 when nothing was accepted (no wrong answer was given).
  double precision() const { return accepted ? double(correct) / accepted : 1; }
  /// NaN when there are no none queries.
  double noMatchRate() const {
    return none ? double(none_rejected) / none : std::numeric_limits<double>::quiet_NaN();
  }
  double shortlistRecall() const { return in_index ? double(shortlisted) / in_index : 0; }
  /// Median of corner_errors (NaN when empty).
  double medianCornerError() const;
};

Summary summarize(const std::vector<QueryResult>& results, int k, int min_inliers);

}  // namespace jaguar::eval
