#include <gtest/gtest.h>

#include <cmath>

#include "tools/eval/metrics.hpp"

namespace jaguar::eval {
namespace {

CandidateResult cand(const std::string& id, int inliers, float dx = 0) {
  CandidateResult c{id, inliers, {}};
  c.corners = {cv::Point2f(0 + dx, 0), cv::Point2f(10 + dx, 0), cv::Point2f(10 + dx, 10),
               cv::Point2f(0 + dx, 10)};
  return c;
}

const std::array<cv::Point2d, 4> kSquare = {cv::Point2d(0, 0), cv::Point2d(10, 0), cv::Point2d(10, 10),
                                            cv::Point2d(0, 10)};

TEST(Metrics, TheAnswerIsTheMostInliersAmongTheFirstK) {
  QueryResult q{"a", std::nullopt, {cand("b", 30), cand("a", 50), cand("c", 50), cand("d", 90)}};
  EXPECT_EQ(answer(q, 1, 20), 0u);            // b, alone
  EXPECT_EQ(answer(q, 2, 20), 1u);            // a beats b
  EXPECT_EQ(answer(q, 3, 20), 1u);            // a and c tie: the first
  EXPECT_EQ(answer(q, 10, 20), 3u);           // d; K past the list is the whole list
  EXPECT_EQ(answer(q, 1, 31), std::nullopt);  // b below the threshold
  EXPECT_EQ(answer(q, 0, 1), std::nullopt);
}

// A retry's shortlist answers only where the first shortlist's first k, and those of the
// retries before it, give nothing.
TEST(Metrics, ARetryAnswersWhereTheTriesBeforeGiveNothing) {
  QueryResult q{"a",
                std::nullopt,
                {cand("b", 10), cand("a", 30)},
                {{cand("a", 25), cand("c", 40)}, {cand("d", 60), cand("a", 70)}}};
  EXPECT_EQ(answered(q, 2, 20), &q.candidates[1]);  // the first shortlist's a
  EXPECT_EQ(answered(q, 1, 20), &q.retries[0][0]);  // b is under 20: the first retry's first
  EXPECT_EQ(answered(q, 1, 26), &q.retries[1][0]);  // nothing reaches 26 in the first two firsts
  EXPECT_EQ(answered(q, 1, 61), nullptr);
  EXPECT_EQ(answered(q, 2, 35), &q.retries[0][1]);
  EXPECT_EQ(answered(q, 2, 41), &q.retries[1][1]);
  const Summary s = summarize({q}, 1, 20);
  EXPECT_EQ(s.correct, 1);
  EXPECT_EQ(s.shortlisted, 0);                  // recall counts the first shortlist only
  EXPECT_EQ(summarize({q}, 1, 26).correct, 0);  // d answers: wrong
  EXPECT_EQ(summarize({q}, 1, 26).accepted, 1);
  q.retries.clear();
  EXPECT_EQ(answered(q, 1, 20), nullptr);
}

TEST(Metrics, CornerErrorIsTheMeanCornerDistance) {
  EXPECT_DOUBLE_EQ(cornerError(cand("a", 1).corners, kSquare), 0.0);
  EXPECT_DOUBLE_EQ(cornerError(cand("a", 1, 3).corners, kSquare), 3.0);
  std::array<cv::Point2f, 4> one_off = cand("a", 1).corners;
  one_off[2] = {14, 13};  // 5 px off at one corner
  EXPECT_DOUBLE_EQ(cornerError(one_off, kSquare), 1.25);
}

// Five queries worked by hand:
//   q1 truth a: [a 40]            -> right at K = 1
//   q2 truth b: [c 25, b 60]      -> wrong (c) at K = 1, right at K = 2
//   q3 truth d: [e 10, f 5]       -> no answer; d never shortlisted
//   q4 none:    [g 12]            -> rejected
//   q5 none:    [h 33]            -> wrongly accepted
TEST(Metrics, SummaryOfHandComputedCases) {
  std::vector<QueryResult> r = {
      {"a", kSquare, {cand("a", 40, 2)}},
      {"b", kSquare, {cand("c", 25), cand("b", 60, 4)}},
      {"d", std::nullopt, {cand("e", 10), cand("f", 5)}},
      {"", std::nullopt, {cand("g", 12)}},
      {"", std::nullopt, {cand("h", 33)}},
  };
  const Summary k1 = summarize(r, 1, 20);
  EXPECT_EQ(k1.queries, 5);
  EXPECT_EQ(k1.in_index, 3);
  EXPECT_EQ(k1.none, 2);
  EXPECT_EQ(k1.correct, 1);
  EXPECT_DOUBLE_EQ(k1.accuracy(), 1.0 / 3);
  EXPECT_EQ(k1.accepted, 3);  // a, c, h
  EXPECT_DOUBLE_EQ(k1.precision(), 1.0 / 3);
  EXPECT_DOUBLE_EQ(k1.noMatchRate(), 0.5);
  EXPECT_DOUBLE_EQ(k1.shortlistRecall(), 1.0 / 3);
  ASSERT_EQ(k1.corner_errors.size(), 1u);
  EXPECT_DOUBLE_EQ(k1.medianCornerError(), 2.0);

  const Summary k2 = summarize(r, 2, 20);
  EXPECT_EQ(k2.correct, 2);
  EXPECT_DOUBLE_EQ(k2.accuracy(), 2.0 / 3);
  EXPECT_DOUBLE_EQ(k2.precision(), 2.0 / 3);  // a, b right; h wrong
  EXPECT_DOUBLE_EQ(k2.shortlistRecall(), 2.0 / 3);
  EXPECT_DOUBLE_EQ(k2.medianCornerError(), 3.0);  // median of 2 and 4

  const Summary strict = summarize(r, 2, 50);  // only b (60) passes
  EXPECT_EQ(strict.accepted, 1);
  EXPECT_DOUBLE_EQ(strict.precision(), 1.0);
  EXPECT_DOUBLE_EQ(strict.noMatchRate(), 1.0);
}

TEST(Metrics, EmptyInputsHaveDefinedValues) {
  const Summary s = summarize({}, 1, 20);
  EXPECT_EQ(s.queries, 0);
  EXPECT_EQ(s.accuracy(), 0.0);
  EXPECT_EQ(s.precision(), 1.0);
  EXPECT_TRUE(std::isnan(s.medianCornerError()));
}

}  // namespace
}  // namespace jaguar::eval
