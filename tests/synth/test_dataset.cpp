#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "tools/synth/dataset.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar::synth {
namespace {

// Without source photos (tests never read ../shared): procedural textures, and the system's
// fonts where installed (Hershey otherwise).
const CoverMaterials& materials() {
  static const CoverMaterials m({}, CoverMaterials::systemFonts());
  return m;
}

bool identical(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(Covers, AreDeterministicAndDistinct) {
  const cv::Mat a = makeCover(materials(), 5, 17);
  EXPECT_EQ(a.size(), cv::Size(375, 500));
  EXPECT_EQ(a.type(), CV_8UC3);
  EXPECT_TRUE(identical(a, makeCover(materials(), 5, 17)));
  EXPECT_FALSE(identical(a, makeCover(materials(), 5, 18)));  // another index
  EXPECT_FALSE(identical(a, makeCover(materials(), 6, 17)));  // another seed
  EXPECT_EQ(coverTitle(5, 17), coverTitle(5, 17));
  EXPECT_FALSE(coverTitle(5, 17).empty());
  // Distinct: mean absolute difference between neighbouring covers is large.
  for (uint64_t i = 0; i < 5; ++i) {
    cv::Mat d;
    cv::absdiff(makeCover(materials(), 1, i), makeCover(materials(), 1, i + 1), d);
    EXPECT_GT(cv::mean(d)[0] + cv::mean(d)[1] + cv::mean(d)[2], 30.0) << i;
  }
}

// TrueType text (FreeType): ink above the baseline from the origin on, as wide as textWidth
// says, in the colour asked for; wider for longer text and larger sizes.
TEST(Covers, TrueTypeTextLandsWhereItsMetricsSay) {
  if (materials().fontCount() == 0) GTEST_SKIP() << "no fonts-dejavu installed";
  cv::Mat image(100, 400, CV_8UC3, cv::Scalar(255, 255, 255));
  const std::string text = "Jaguar Mobile";
  const int width = materials().textWidth(text, 40, 0);
  materials().drawText(image, text, cv::Point(20, 70), 40, cv::Scalar(0, 0, 200), 0);
  cv::Mat ink;
  cv::inRange(image, cv::Scalar(0, 0, 0), cv::Scalar(250, 250, 255), ink);
  const cv::Rect box = cv::boundingRect(ink);
  ASSERT_GT(cv::countNonZero(ink), 300);
  EXPECT_GE(box.x, 14) << "a J may reach a little left of the origin";
  EXPECT_LE(box.x, 26);
  EXPECT_NEAR(box.width, width, 0.15 * width);
  EXPECT_GT(70 - box.y, 22) << "capitals rise about the cap height above the baseline";
  EXPECT_LE(box.y + box.height, 70 + 12) << "only descenders go below it";
  cv::Mat solid;  // fully covered pixels are the colour asked for
  cv::inRange(image, cv::Scalar(0, 0, 190), cv::Scalar(10, 10, 210), solid);
  EXPECT_GT(cv::countNonZero(solid), 100);
  EXPECT_GT(materials().textWidth(text + text, 40, 0), width * 3 / 2);
  EXPECT_GT(materials().textWidth(text, 80, 0), width * 3 / 2);
}

TEST(Queries, AreDeterministic) {
  const cv::Mat cover = makeCover(materials(), 1, 3);
  const SyntheticQuery a = makeQuery(cover, materials(), 9), b = makeQuery(cover, materials(), 9);
  EXPECT_TRUE(identical(a.image, b.image));
  EXPECT_EQ(a.corners, b.corners);
  EXPECT_FALSE(identical(a.image, makeQuery(cover, materials(), 10).image));
  EXPECT_EQ(a.image.size(), cv::Size(400, 533));
}

// The ground truth maps the cover onto itself: warping the photo back through the corners'
// homography gives the cover (up to the lighting, blur, noise and JPEG of the photo).
TEST(Queries, TrueCornersMapThePhotoBackOntoTheCover) {
  QueryOptions o;
  o.glare_probability = 0;  // glare hides the cover locally; the geometry is what is tested
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    const cv::Mat cover = makeCover(materials(), 2, seed);
    const SyntheticQuery q = makeQuery(cover, materials(), seed, o);
    // Corners inside the frame, the area fraction in range, H consistent with the corners.
    std::vector<cv::Point2f> quad;
    for (const cv::Point2d& c : q.corners) {
      EXPECT_GE(c.x, -0.5);
      EXPECT_GE(c.y, -0.5);
      EXPECT_LE(c.x, o.width - 0.5);
      EXPECT_LE(c.y, o.height - 0.5);
      quad.emplace_back(c);
    }
    const double area = cv::contourArea(quad) / (o.width * o.height);
    EXPECT_LE(area, o.max_area + 1e-9) << seed;
    EXPECT_GE(area, 0.05) << seed;  // shrunk below min_area only to fit the frame
    const cv::Point2d tl = applyHomography(q.H, {-0.5, -0.5});
    EXPECT_NEAR(tl.x, q.corners[0].x, 1e-3);  // H comes from float corners
    EXPECT_NEAR(tl.y, q.corners[0].y, 1e-3);
    // Back-warp from the corners alone (as a user of the CSV would) and compare.
    const std::vector<cv::Point2f> from = {{-0.5f, -0.5f},
                                           {float(cover.cols) - 0.5f, -0.5f},
                                           {float(cover.cols) - 0.5f, float(cover.rows) - 0.5f},
                                           {-0.5f, float(cover.rows) - 0.5f}};
    const cv::Matx33d H(cv::getPerspectiveTransform(from, quad));
    cv::Mat back;
    cv::warpPerspective(q.image, back, cv::Mat(H.inv()), cover.size(), cv::INTER_LINEAR);
    cv::Mat a, b;
    cv::cvtColor(cover, a, cv::COLOR_BGR2GRAY);
    cv::cvtColor(back, b, cv::COLOR_BGR2GRAY);
    cv::GaussianBlur(a, a, {0, 0}, 2.5);  // compare structure, not the photo's fine detail
    cv::GaussianBlur(b, b, {0, 0}, 2.5);
    cv::Mat ncc;
    cv::matchTemplate(b, a, ncc, cv::TM_CCOEFF_NORMED);
    const float right = ncc.at<float>(0, 0);
    EXPECT_GT(right, 0.8) << "seed " << seed;
    // A cover it does not show correlates far less.
    cv::Mat other;
    cv::cvtColor(makeCover(materials(), 2, seed + 100), other, cv::COLOR_BGR2GRAY);
    cv::GaussianBlur(other, other, {0, 0}, 2.5);
    cv::matchTemplate(b, other, ncc, cv::TM_CCOEFF_NORMED);
    EXPECT_LT(ncc.at<float>(0, 0), right - 0.2) << "seed " << seed;
  }
}

TEST(Queries, BadOptionsAreRefused) {
  QueryOptions o;
  o.min_area = 0.9;
  o.max_area = 0.5;
  EXPECT_THROW(o.check(), std::invalid_argument);
  o = {};
  o.max_tilt_deg = 85;
  EXPECT_THROW(o.check(), std::invalid_argument);
  EXPECT_THROW(makeQuery(cv::Mat(), materials(), 1), std::invalid_argument);
}

}  // namespace
}  // namespace jaguar::synth
