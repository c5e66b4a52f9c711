#include "recognition/frame_decode.hpp"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

namespace jaguar {
namespace {

uint32_t bigEndian(const uint8_t* p, int bytes) {
  uint32_t v = 0;
  for (int i = 0; i < bytes; ++i) v = (v << 8) | p[i];
  return v;
}

uint32_t littleEndian(const uint8_t* p, int bytes) {
  uint32_t v = 0;
  for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

bool isWebp(std::span<const uint8_t> b) {
  return b.size() >= 16 && std::equal(b.begin(), b.begin() + 4, "RIFF") &&
         std::equal(b.begin() + 8, b.begin() + 12, "WEBP");
}

// A WebP's size from its first chunk: lossy (VP8), lossless (VP8L) or extended (VP8X).
bool webpDimensions(std::span<const uint8_t> b, int64_t& width, int64_t& height) {
  if (b.size() < 30) return false;
  const auto chunk = [&](const char* name) { return std::equal(b.begin() + 12, b.begin() + 16, name); };
  if (chunk("VP8 ")) {
    if (b[23] != 0x9D || b[24] != 0x01 || b[25] != 0x2A) return false;  // the key frame's start code
    width = littleEndian(&b[26], 2) & 0x3FFF;
    height = littleEndian(&b[28], 2) & 0x3FFF;
    return true;
  }
  if (chunk("VP8L")) {
    if (b[20] != 0x2F) return false;
    const uint32_t v = littleEndian(&b[21], 4);
    width = int64_t(v & 0x3FFF) + 1;
    height = int64_t((v >> 14) & 0x3FFF) + 1;
    return true;
  }
  if (chunk("VP8X")) {
    width = int64_t(littleEndian(&b[24], 3)) + 1;
    height = int64_t(littleEndian(&b[27], 3)) + 1;
    return true;
  }
  return false;
}

}  // namespace

bool isJpeg(std::span<const uint8_t> b) { return b.size() >= 2 && b[0] == 0xFF && b[1] == 0xD8; }

bool looksComplete(std::span<const uint8_t> b) {
  // A WebP says its length: the RIFF size plus its 8-byte header.
  if (isWebp(b)) return uint64_t(littleEndian(&b[4], 4)) + 8 <= b.size();
  const size_t tail = std::min<size_t>(b.size(), 4096);
  if (isJpeg(b)) {
    for (size_t i = b.size() - tail; i + 1 < b.size(); ++i)
      if (b[i] == 0xFF && b[i + 1] == 0xD9) return true;
    return false;
  }
  static const char iend[] = "IEND";
  return std::search(b.end() - std::ptrdiff_t(std::min<size_t>(tail, 64)), b.end(), iend, iend + 4) !=
         b.end();
}

bool imageDimensions(std::span<const uint8_t> b, int64_t& width, int64_t& height) {
  if (isWebp(b)) return webpDimensions(b, width, height);
  static const uint8_t png[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (b.size() >= 24 && std::equal(png, png + 8, b.begin())) {
    if (!std::equal(b.begin() + 12, b.begin() + 16, "IHDR")) return false;
    width = bigEndian(&b[16], 4);
    height = bigEndian(&b[20], 4);
    return true;
  }
  if (b.size() < 4 || !isJpeg(b)) return false;
  size_t i = 2;
  while (i + 4 <= b.size()) {
    if (b[i] != 0xFF) return false;
    const uint8_t marker = b[i + 1];
    if (marker == 0xFF) {  // fill byte
      ++i;
      continue;
    }
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) {  // no length
      i += 2;
      continue;
    }
    const size_t length = bigEndian(&b[i + 2], 2);
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (sof) {
      if (i + 9 > b.size()) return false;
      height = bigEndian(&b[i + 5], 2);
      width = bigEndian(&b[i + 7], 2);
      return true;
    }
    if (marker == 0xDA || length < 2) return false;  // scan data before any frame header
    i += 2 + length;
  }
  return false;
}

DecodedFrame decodeFrame(std::span<const uint8_t> bytes, int64_t max_pixels) {
  DecodedFrame d;
  int64_t width = 0, height = 0;
  if (isJpeg(bytes) && imageDimensions(bytes, width, height))
    for (const int r : {8, 4, 2})
      if (width % r == 0 && height % r == 0 && (width / r) * (height / r) >= max_pixels) {
        d.reduction = r;
        break;
      }
  const int flags = d.reduction == 8   ? cv::IMREAD_REDUCED_GRAYSCALE_8
                    : d.reduction == 4 ? cv::IMREAD_REDUCED_GRAYSCALE_4
                    : d.reduction == 2 ? cv::IMREAD_REDUCED_GRAYSCALE_2
                                       : cv::IMREAD_GRAYSCALE;
  const cv::Mat encoded(1, int(bytes.size()), CV_8U, const_cast<uint8_t*>(bytes.data()));
  try {
    d.image = cv::imdecode(encoded, flags);
  } catch (const cv::Exception&) {  // its text names OpenCV's sources, not the client's problem
    throw std::invalid_argument("the image does not decode (a damaged JPEG or PNG)");
  }
  if (d.image.empty())
    throw std::invalid_argument("the image does not decode (not a JPEG or PNG, or truncated)");
  // EXIF orientation may have turned the frame: its size is the decoded one's, times r.
  d.frame = cv::Size(d.image.cols * d.reduction, d.image.rows * d.reduction);
  return d;
}

}  // namespace jaguar
