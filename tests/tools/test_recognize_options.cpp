// Recognition's command-line options (host/recognize_options.hpp), as jaguar-server,
// jaguar-eval, jaguar-recognize and jaguar-bench latency parse them.
#include <gtest/gtest.h>

#include <stdexcept>

#include "host/recognize_options.hpp"

namespace jaguar {
namespace {

RecognizeOptions parse(std::vector<std::string> args) {
  CLI::App app;
  RecognizeOptions o;
  cli::addRecognizeOptions(app, o);
  std::reverse(args.begin(), args.end());  // CLI11 takes them last first
  app.parse(args);
  cli::finishRecognizeOptions(o);
  return o;
}

TEST(RetryOptions, DefaultsListsAndNone) {
  const std::vector<RetryStep> d = parse({}).retry.steps();
  ASSERT_EQ(d.size(), 4u);
  EXPECT_EQ(d[0].scale, RecognizeOptions{}.retry.scale);
  EXPECT_FALSE(d[0].equalise);
  EXPECT_EQ(d[1].scale, 1.0);
  EXPECT_EQ(d[2].scale, 0.5);
  EXPECT_TRUE(d[2].equalise);
  EXPECT_TRUE(d[3].fisher);

  const std::vector<RetryStep> one =
      parse({"--retry-scale", "0", "--equalised-retry-scales", "0.6", "--fisher-retry", "off"}).retry.steps();
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].scale, 0.6);
  EXPECT_TRUE(one[0].equalise);
  EXPECT_FALSE(one[0].fisher);

  const std::vector<RetryStep> fisher =
      parse({"--retry-scale", "0", "--equalised-retry-scales", "0"}).retry.steps();
  ASSERT_EQ(fisher.size(), 1u);
  EXPECT_TRUE(fisher[0].fisher);
  EXPECT_TRUE(parse({"--retry-scale", "0", "--equalised-retry-scales", "0", "--fisher-retry", "OFF"})
                  .retry.steps()
                  .empty());
  EXPECT_EQ(parse({"--equalised-retry-scales", "1,0.7,0.5", "--fisher-retry", "on"}).retry.steps().size(),
            5u);
}

TEST(RetryOptions, BadScalesAreRefused) {
  EXPECT_THROW(parse({"--retry-scale", "1"}), std::invalid_argument);
  EXPECT_THROW(parse({"--retry-scale", "-0.5"}), std::invalid_argument);
  EXPECT_THROW(parse({"--equalised-retry-scales", "1,2"}), std::invalid_argument);
  EXPECT_THROW(parse({"--equalised-retry-scales", "-1"}), std::invalid_argument);
  EXPECT_THROW(parse({"--retry-scale", "x"}), CLI::ParseError);
  EXPECT_THROW(parse({"--fisher-retry", "maybe"}), CLI::ParseError);
}

TEST(VerificationOptions, DefaultsOffAndBadValues) {
  const RecognizeOptions d = parse({});
  EXPECT_EQ(d.verify.guided_min_inliers, RecognizeOptions{}.verify.guided_min_inliers);
  EXPECT_GT(d.verify.guided_min_inliers, 0);
  EXPECT_TRUE(d.verify.plausible_views);
  EXPECT_EQ(d.verify.min_cells, RecognizeOptions{}.verify.min_cells);
  const RecognizeOptions off = parse({"--guided-min", "0", "--plausible-views", "off", "--min-cells", "0"});
  EXPECT_EQ(off.verify.guided_min_inliers, 0);
  EXPECT_FALSE(off.verify.plausible_views);
  EXPECT_EQ(off.verify.min_cells, 0);
  EXPECT_EQ(parse({"--guided-min", "12", "--min-cells", "16"}).verify.guided_min_inliers, 12);
  EXPECT_THROW(parse({"--guided-min", "3"}), std::invalid_argument);  // fewer than a homography needs
  EXPECT_THROW(parse({"--min-cells", "17"}), std::invalid_argument);  // the grid has 16
  EXPECT_FLOAT_EQ(parse({"--min-vote-score", "0"}).verify.min_vote_score, 0.0f);
  EXPECT_THROW(parse({"--min-vote-score", "-0.5"}), std::invalid_argument);
  EXPECT_THROW(parse({"--plausible-views", "maybe"}), CLI::ParseError);
}

}  // namespace
}  // namespace jaguar
