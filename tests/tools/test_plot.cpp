// tools/common/plot.cpp: the figures under docs/.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "tools/common/plot.hpp"

namespace jaguar {
namespace {

// Dark pixels in columns [x0, x1) of the title's band (rows 5-37).
int darkInTitleBand(const cv::Mat& img, int x0, int x1) {
  int n = 0;
  for (int y = 5; y < 38; ++y)
    for (int x = x0; x < x1; ++x)
      if (img.at<cv::Vec3b>(y, x)[0] < 128) ++n;
  return n;
}

TEST(Plot, ALongTitleFitsTheImage) {
  const std::string path =
      (std::filesystem::temp_directory_path() / ("jaguar_plot_" + std::to_string(::getpid()) + ".png"))
          .string();
  tools::PlotOptions o;
  o.title = "Latency: N clients on one server / N server processes (vulkan on llvmpipe, a long device name)";
  tools::writeLinePlot(path, {{"a", {1, 2, 3}, {10, 20, 15}}}, o);
  const cv::Mat img = cv::imread(path);
  std::filesystem::remove(path);
  ASSERT_EQ(img.cols, o.width);
  EXPECT_GT(darkInTitleBand(img, 0, img.cols), 100) << "no title drawn";
  EXPECT_EQ(darkInTitleBand(img, img.cols - 8, img.cols), 0) << "the title runs off the right edge";
  EXPECT_EQ(darkInTitleBand(img, 0, 8), 0) << "the title runs off the left edge";
}

}  // namespace
}  // namespace jaguar
