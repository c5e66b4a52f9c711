#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/vulkan_sift.hpp"
#include "tests/support/vulkan_test.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar {
namespace {

class VulkanSiftTest : public test::VulkanTest {};

cv::Mat testImage(uint64_t seed, int w = 375, int h = 500) {
  synth::TextureOptions t;
  t.seed = seed;
  t.width = w;
  t.height = h;
  return synth::makeTexturedImage(t);
}

struct Agreement {
  double found = 0;              // fraction of OpenCV keypoints with a Vulkan one at the same place
  double median_distance = 0;    // between unit-normalised descriptors of those pairs
  size_t pairs = 0;
};

// Pairs each OpenCV keypoint with a Vulkan keypoint within 1 px, orientation within 5 deg.
Agreement compare(const Features& cpu, const Features& gpu) {
  std::vector<double> distances;
  size_t found = 0;
  for (size_t i = 0; i < cpu.size(); ++i) {
    const Keypoint& a = cpu.keypoints[i];
    int best = -1;
    double best_d = 1e9;
    for (size_t j = 0; j < gpu.size(); ++j) {
      const Keypoint& b = gpu.keypoints[j];
      const double d = std::hypot(a.x - b.x, a.y - b.y);
      double da = std::fabs(a.angle - b.angle);
      da = std::min(da, 360 - da);
      if (d < 1.0 && da < 5.0 && d < best_d) {
        best_d = d;
        best = static_cast<int>(j);
      }
    }
    if (best < 0) continue;
    ++found;
    cv::Mat da, db;
    cv::normalize(cpu.descriptors.row(static_cast<int>(i)), da);
    cv::normalize(gpu.descriptors.row(best), db);
    distances.push_back(cv::norm(da, db));
  }
  Agreement r;
  r.found = cpu.size() ? double(found) / cpu.size() : 0;
  r.pairs = distances.size();
  if (!distances.empty()) {
    std::nth_element(distances.begin(), distances.begin() + distances.size() / 2, distances.end());
    r.median_distance = distances[distances.size() / 2];
  }
  return r;
}

TEST_F(VulkanSiftTest, AgreesWithOpenCvOnTheSameImage) {
  VulkanSift gpu(context());
  OpenCvSift cpu;
  for (uint64_t seed : {1u, 2u}) {
    cv::Mat img = testImage(seed);
    Features a = cpu.extract(img), b = gpu.extract(img);
    Agreement ag = compare(a, b);
    std::printf("seed %llu: opencv %zu, vulkan %zu keypoints; %.1f%% of opencv's found, median descriptor distance %.4f\n",
                static_cast<unsigned long long>(seed), a.size(), b.size(), 100 * ag.found, ag.median_distance);
    EXPECT_EQ(b.descriptors.rows, static_cast<int>(b.size()));
    EXPECT_GT(ag.found, 0.9);
    EXPECT_LT(ag.median_distance, 0.05);
  }
}

}  // namespace
}  // namespace jaguar
