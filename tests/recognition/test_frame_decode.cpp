#include <gtest/gtest.h>

#include <cstdint>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "recognition/frame_decode.hpp"
#include "tests/support/generated_index.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar {
namespace {

constexpr int64_t kCap = 640 * 480;

// A generated colour texture of `size`.
cv::Mat texture(cv::Size size) {
  return synth::makeTexturedImage(test::coverTexture(7, size.width, size.height, 400));
}

std::vector<uint8_t> encode(const cv::Mat& image, const std::string& ext = ".jpg") {
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(cv::imencode(ext, image, bytes, {cv::IMWRITE_JPEG_QUALITY, 92}));
  return bytes;
}

// The JPEG with an EXIF block (APP1) saying "turned 90 degrees clockwise" (orientation 6), as a
// phone held upright writes it.
std::vector<uint8_t> withOrientation6(const std::vector<uint8_t>& jpeg) {
  const uint8_t app1[] = {0xFF, 0xE1, 0x00, 0x22, 'E', 'x', 'i', 'f', 0, 0, 'M', 'M', 0, 0x2A, 0, 0, 0, 8,
                          0,    1,    0x01, 0x12, 0,   3,   0,   0,   0, 1, 0,   6,   0, 0,    0, 0, 0, 0};
  std::vector<uint8_t> out(jpeg.begin(), jpeg.begin() + 2);  // SOI
  out.insert(out.end(), std::begin(app1), std::end(app1));
  out.insert(out.end(), jpeg.begin() + 2, jpeg.end());
  return out;
}

double meanAbsoluteDifference(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  return cv::mean(d)[0];
}

// A large JPEG is decoded reduced by the largest of 8, 4, 2 that its sides divide and that keeps
// the cap's pixels, and its reduced decode is what a full decode downscaled looks like.
TEST(FrameDecode, ALargeJpegIsDecodedReducedToNoLessThanTheCap) {
  struct Case {
    cv::Size size;
    int reduction;
  };
  for (const Case c : {Case{{1280, 960}, 2}, Case{{2560, 1920}, 4}, Case{{5120, 3840}, 8},
                       Case{{1920, 1080}, 2}, Case{{1281, 961}, 1}, Case{{1282, 962}, 2},
                       Case{{1200, 600}, 1}, Case{{640, 480}, 1}, Case{{300, 400}, 1}}) {
    const cv::Mat colour = texture(c.size);
    const DecodedFrame d = decodeFrame(encode(colour), kCap);
    SCOPED_TRACE(std::to_string(c.size.width) + "x" + std::to_string(c.size.height));
    EXPECT_EQ(d.reduction, c.reduction);
    EXPECT_EQ(d.frame, c.size);
    EXPECT_EQ(d.image.type(), CV_8UC1);
    EXPECT_EQ(d.image.size(), cv::Size(c.size.width / c.reduction, c.size.height / c.reduction));
    if (c.reduction > 1) {
      EXPECT_GE(int64_t(d.image.total()), kCap);
      cv::Mat grey, smaller;
      cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
      cv::resize(grey, smaller, d.image.size(), 0, 0, cv::INTER_AREA);
      EXPECT_LT(meanAbsoluteDifference(d.image, smaller), 3.0);
    }
  }
}

TEST(FrameDecode, PngIsDecodedWholeAndGrey) {
  const DecodedFrame d = decodeFrame(encode(texture({1280, 960}), ".png"), kCap);
  EXPECT_EQ(d.reduction, 1);
  EXPECT_EQ(d.image.size(), cv::Size(1280, 960));
  EXPECT_EQ(d.image.type(), CV_8UC1);
}

// The frame's size is the one its EXIF orientation gives, as the answer's corners are in it.
TEST(FrameDecode, TheFrameIsTurnedAsItsExifSays) {
  const DecodedFrame d = decodeFrame(withOrientation6(encode(texture({1280, 960}))), kCap);
  EXPECT_EQ(d.reduction, 2);
  EXPECT_EQ(d.frame, cv::Size(960, 1280));
  EXPECT_EQ(d.image.size(), cv::Size(480, 640));
}

TEST(FrameDecode, BytesThatDoNotDecodeAreRefusedWithTheReason) {
  const std::vector<uint8_t> jpeg = encode(texture({1280, 960}));
  for (const std::vector<uint8_t>& bad : {std::vector<uint8_t>{'h', 'e', 'l', 'l', 'o'},
                                          std::vector<uint8_t>(jpeg.begin(), jpeg.begin() + 40)}) {
    try {
      decodeFrame(bad, kCap);
      ADD_FAILURE() << bad.size() << " bytes decoded";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("does not decode"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace jaguar
