// Reference rating (recognition/rating.hpp): a textured cover rates high and a nearly flat image
// low, the same on every run; an image too close to an existing reference names it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "recognition/rating.hpp"
#include "recognition/recognizer.hpp"
#include "tests/support/generated_index.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar {
namespace {

synth::TextureOptions cover(uint64_t seed) { return test::coverTexture(seed); }

// A plain gradient with two shapes and no text: a few features, too few to survive a distant view.
cv::Mat nearlyFlat() {
  synth::TextureOptions t = test::coverTexture(5);
  t.shapes = 2;
  t.text_lines = 0;
  t.noise_sigma = 0;
  return synth::makeTexturedImage(t);
}

TEST(Rating, TexturedCoversRateHighAndFlatImagesLow) {
  OpenCvSift sift;
  const Rating textured = rateReference(synth::makeTexturedImage(cover(3)), sift);
  const Rating flat = rateReference(nearlyFlat(), sift);
  std::printf("scores: textured %d (%d features), flat %d (%d features)\n", textured.score, textured.features,
              flat.score, flat.features);
  EXPECT_GE(textured.score, 80);
  EXPECT_GT(flat.features, 0) << "the marks give some features";
  EXPECT_LE(flat.score, 30);
  EXPECT_EQ(textured.correct.size(), 6u);  // three sizes, two views each
  // Large views keep more correct matches than small ones.
  EXPECT_GT(textured.correct.front() + textured.correct[1], textured.correct[4] + textured.correct.back());
  EXPECT_EQ(rateReference(synth::makeTexturedImage(cover(3)), sift).correct, textured.correct);
  EXPECT_THROW(rateReference(cv::Mat(), sift), std::invalid_argument);
}

TEST(Rating, AnImageTooCloseToAReferenceNamesIt) {
  const auto dir = std::filesystem::temp_directory_path() / ("jaguar_rating_" + std::to_string(::getpid()));
  {
    const IndexFile index = test::writeGeneratedIndex(dir, 4, 700, cover);
    Recognizer recognizer(index, nullptr);
    // cover1 again (a duplicate someone adds under another id), a little darker.
    cv::Mat again = synth::makeTexturedImage(cover(701));
    again.convertTo(again, -1, 0.9, 0);
    const std::vector<SimilarReference> similar = similarReferences(recognizer, again);
    ASSERT_FALSE(similar.empty());
    EXPECT_EQ(similar[0].id, "cover1");
    EXPECT_GT(similar[0].share, 0.3) << "the same picture: most of its features confirmed";
    EXPECT_TRUE(similarReferences(recognizer, again, "cover1").empty()) << "itself is not a duplicate";
    EXPECT_TRUE(similarReferences(recognizer, synth::makeTexturedImage(cover(799))).empty());
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace jaguar
