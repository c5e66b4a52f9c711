#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "host/image_check.hpp"
#include "recognition/frame_decode.hpp"

namespace jaguar {
namespace {

std::vector<uint8_t> bytes(const std::string& s) { return {s.begin(), s.end()}; }

// A PNG signature and IHDR chunk announcing width x height, then an IEND chunk.
std::vector<uint8_t> pngHeader(uint32_t width, uint32_t height) {
  std::string s = "\x89PNG\r\n\x1a\n";
  s += std::string("\0\0\0\x0dIHDR", 8);
  for (uint32_t v : {width, height})
    for (int shift = 24; shift >= 0; shift -= 8) s.push_back(char((v >> shift) & 0xFF));
  s += std::string("\x08\x02\0\0\0", 5) + "crc!" + std::string("\0\0\0\0IEND\xae\x42\x60\x82", 12);
  return bytes(s);
}

TEST(ImageCheckTest, SizesAreReadFromTheHeaderAndBounded) {
  int64_t w = 0, h = 0;
  ASSERT_TRUE(imageDimensions(pngHeader(640, 480), w, h));
  EXPECT_EQ(w, 640);
  EXPECT_EQ(h, 480);
  EXPECT_FALSE(checkImageBody(pngHeader(640, 480), 640 * 480));
  EXPECT_EQ(checkImageBody(pngHeader(641, 480), 640 * 480).kind, "too_many_pixels");
  const ImageProblem empty = checkImageBody(pngHeader(0, 480), 640 * 480);
  EXPECT_EQ(empty.status, 400);
  EXPECT_EQ(empty.kind, "bad_image");
  EXPECT_NE(empty.message.find("0x480: no pixels"), std::string::npos) << empty.message;
  // Found by the fuzz target: 2^32 - 1 squared overflowed the product (undefined behaviour).
  const ImageProblem huge = checkImageBody(pngHeader(0xFFFFFFFFu, 0xFFFFFFFFu), 4096ll * 4096);
  EXPECT_EQ(huge.status, 422);
  EXPECT_EQ(huge.kind, "too_many_pixels");
  EXPECT_EQ(checkImageBody(bytes(""), 100).kind, "empty_body");
  EXPECT_EQ(checkImageBody(bytes("GIF89a...."), 100).kind, "not_an_image");
}

TEST(ImageCheckTest, WebpSizesAreReadLossyAndLossless) {
  cv::Mat image(120, 200, CV_8UC3);
  cv::randu(image, 0, 255);
  for (const int quality : {80, 101}) {  // VP8 (lossy), VP8L (lossless)
    std::vector<uint8_t> webp;
    ASSERT_TRUE(cv::imencode(".webp", image, webp, {cv::IMWRITE_WEBP_QUALITY, quality}));
    int64_t w = 0, h = 0;
    ASSERT_TRUE(imageDimensions(webp, w, h)) << quality;
    EXPECT_EQ(w, 200) << quality;
    EXPECT_EQ(h, 120) << quality;
    EXPECT_FALSE(checkImageBody(webp, 200 * 120)) << quality;
    EXPECT_EQ(checkImageBody(webp, 200 * 119).kind, "too_many_pixels");
    webp.resize(webp.size() - 10);
    EXPECT_EQ(checkImageBody(webp, 200 * 120).kind, "truncated_image") << quality;
  }
}

}  // namespace
}  // namespace jaguar
