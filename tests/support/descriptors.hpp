// Generated SIFT-like descriptors for the matcher and encoder tests.
#pragma once

#include <opencv2/core.hpp>

#include "pipeline/matcher.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar::test {

/// Integer-valued descriptors in 0..255, as SIFT's (CV_32F, rows x 128): fresh for every seed.
inline cv::Mat randomDescriptors(int rows, uint64_t seed) {
  const auto v = randomUints(size_t(rows) * kDescriptorLength, seed, 255);
  cv::Mat m(rows, kDescriptorLength, CV_32F);
  for (size_t i = 0; i < v.size(); ++i) m.ptr<float>()[i] = float(v[i]);
  return m;
}

}  // namespace jaguar::test
