#include "tools/eval/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace jaguar::eval {

namespace {
std::optional<size_t> best(const std::vector<CandidateResult>& candidates, int k, int min_inliers) {
  std::optional<size_t> best;
  for (size_t i = 0; i < candidates.size() && i < size_t(std::max(k, 0)); ++i) {
    const int n = candidates[i].inliers;
    if (n >= min_inliers && (!best || n > candidates[*best].inliers)) best = i;
  }
  return best;
}
}  // namespace

std::optional<size_t> answer(const QueryResult& q, int k, int min_inliers) {
  return best(q.candidates, k, min_inliers);
}

const CandidateResult* answered(const QueryResult& q, int k, int min_inliers) {
  if (const std::optional<size_t> a = best(q.candidates, k, min_inliers)) return &q.candidates[*a];
  for (const std::vector<CandidateResult>& retry : q.retries)
    if (const std::optional<size_t> a = best(retry, k, min_inliers)) return &retry[*a];
  return nullptr;
}

double cornerError(const std::array<cv::Point2f, 4>& a, const std::array<cv::Point2d, 4>& b) {
  double sum = 0;
  for (size_t i = 0; i < 4; ++i) sum += std::hypot(double(a[i].x) - b[i].x, double(a[i].y) - b[i].y);
  return sum / 4;
}

double Summary::medianCornerError() const {
  if (corner_errors.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::vector<double> v = corner_errors;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

Summary summarize(const std::vector<QueryResult>& results, int k, int min_inliers) {
  Summary s;
  for (const QueryResult& q : results) {
    ++s.queries;
    const CandidateResult* a = answered(q, k, min_inliers);
    const bool none = q.truth.empty();
    none ? ++s.none : ++s.in_index;
    if (a) {
      ++s.accepted;
      if (!none && a->id == q.truth) {
        ++s.correct;
        if (q.true_corners) s.corner_errors.push_back(cornerError(a->corners, *q.true_corners));
      }
    } else if (none) {
      ++s.none_rejected;
    }
    if (!none)
      for (size_t i = 0; i < q.candidates.size() && i < size_t(std::max(k, 0)); ++i)
        if (q.candidates[i].id == q.truth) {
          ++s.shortlisted;
          break;
        }
  }
  return s;
}

}  // namespace jaguar::eval
