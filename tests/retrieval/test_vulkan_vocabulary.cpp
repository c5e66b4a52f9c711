#include <gtest/gtest.h>

#include <random>

#include "retrieval/vulkan_vocabulary.hpp"
#include "runtime/error.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class VulkanVocabularyTest : public test::VulkanTest {};

// SIFT-like rows (uint8, N x 128) around `prototypes` random prototypes, with spread noise, as
// real descriptors cluster: most lie clearly nearer one centre than any other.
cv::Mat descriptorsAround(int prototypes, int rows, uint64_t seed, int spread) {
  std::mt19937_64 rng(seed);
  std::vector<std::vector<int>> proto(size_t(prototypes), std::vector<int>(128));
  for (auto& p : proto)
    for (int& v : p) v = int(rng() % 120);
  cv::Mat d(rows, 128, CV_8U);
  for (int i = 0; i < rows; ++i) {
    const auto& p = proto[size_t(rng() % uint64_t(prototypes))];
    for (int c = 0; c < 128; ++c)
      d.at<uint8_t>(i, c) =
          uint8_t(std::clamp(p[size_t(c)] + int(rng() % uint64_t(2 * spread + 1)) - spread, 0, 255));
  }
  return d;
}

Vocabulary tree(const cv::Mat& d, int branching, int depth) {
  VocabularyOptions o;
  o.branching = branching;
  o.depth = depth;
  o.max_samples = 100000;
  return Vocabulary::train(d, o);
}

// The share of words the device gives as the CPU does.
double agreement(const std::vector<uint32_t>& a, const std::vector<uint32_t>& b) {
  EXPECT_EQ(a.size(), b.size());
  size_t same = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) same += a[i] == b[i];
  return a.empty() ? 1.0 : double(same) / double(a.size());
}

TEST_F(VulkanVocabularyTest, GivesTheCpuWordsOfAlmostEveryDescriptor) {
  const Vocabulary v = tree(descriptorsAround(300, 20000, 1, 20), 10, 4);
  ASSERT_GT(v.words(), 1000u);
  VulkanVocabulary device(context(), v);
  const cv::Mat queries = descriptorsAround(300, 3000, 1, 25);  // the same prototypes, new noise
  for (const int alternatives : {1, 3}) {
    const std::vector<uint32_t> cpu = v.quantize(queries, alternatives);
    const std::vector<uint32_t> gpu = device.quantize(queries, alternatives);
    ASSERT_EQ(gpu.size(), size_t(queries.rows) * size_t(alternatives));
    // Rounding differs (sums in another order): only near ties may go the other way.
    EXPECT_GE(agreement(cpu, gpu), 0.995) << alternatives << " alternatives";
    for (uint32_t w : gpu) ASSERT_LT(w, v.words());
  }
  // The signatures in the nearest words, as the CPU's (where the word is the same): a bit
  // whose dot product lies within rounding of zero may differ.
  std::vector<uint64_t> gpu_signatures;
  const std::vector<uint32_t> gpu_words = device.quantize(queries, 1, &gpu_signatures);
  ASSERT_EQ(gpu_signatures.size(), size_t(queries.rows));
  const std::vector<uint64_t> cpu_signatures = v.signatures(queries, gpu_words);
  size_t same = 0;
  for (size_t i = 0; i < cpu_signatures.size(); ++i) same += cpu_signatures[i] == gpu_signatures[i];
  EXPECT_GE(double(same) / double(cpu_signatures.size()), 0.99);
  EXPECT_EQ(gpu_words, device.quantize(queries, 1));
  EXPECT_EQ(device.pieces(), 1u);
  // The centres in four pieces: the words do not change.
  const uint64_t quarter = (v.centres().size_bytes() / 4 / 512 + 1) * 512;
  VulkanVocabulary pieces(context(), v, quarter);
  EXPECT_EQ(pieces.pieces(), 4u);
  EXPECT_EQ(pieces.quantize(queries, 3), device.quantize(queries, 3));
  std::vector<uint64_t> piece_signatures;
  pieces.quantize(queries, 1, &piece_signatures);
  EXPECT_EQ(piece_signatures, gpu_signatures);
  EXPECT_THROW(VulkanVocabulary(context(), v, quarter / 2), DeviceLimitError);  // eight would be needed
  cv::Mat floats;
  queries.convertTo(floats, CV_32F);
  EXPECT_EQ(device.quantize(floats), device.quantize(queries));
  EXPECT_TRUE(device.quantize(cv::Mat()).empty());
  EXPECT_THROW(device.quantize(queries, 11), std::invalid_argument);
}

TEST_F(VulkanVocabularyTest, TreesTheKernelCannotTakeAreRefused) {
  const Vocabulary wide = tree(descriptorsAround(60, 3000, 2, 10), 20, 1);
  EXPECT_FALSE(VulkanVocabulary::fits(context().device(), wide));
  EXPECT_THROW(VulkanVocabulary(context(), wide), DeviceLimitError);
  EXPECT_FALSE(VulkanVocabulary::fits(context().device(), Vocabulary{}));
}

}  // namespace
}  // namespace jaguar
