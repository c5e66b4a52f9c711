#include "host/image_check.hpp"

#include <algorithm>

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

bool looksComplete(std::span<const uint8_t> b) {
  // A WebP says its length: the RIFF size plus its 8-byte header.
  if (isWebp(b)) return uint64_t(littleEndian(&b[4], 4)) + 8 <= b.size();
  const size_t tail = std::min<size_t>(b.size(), 4096);
  if (b.size() >= 2 && b[0] == 0xFF && b[1] == 0xD8) {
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
  if (b.size() < 4 || b[0] != 0xFF || b[1] != 0xD8) return false;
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

ImageProblem checkImageBody(std::span<const uint8_t> body, int64_t max_pixels) {
  int64_t w = 0, h = 0;
  if (body.empty()) return {400, "empty_body", "the body must be a JPEG, PNG or WebP image"};
  if (!imageDimensions(body, w, h)) return {400, "not_an_image", "the body is not a JPEG, PNG or WebP image"};
  if (!looksComplete(body)) return {400, "truncated_image", "the image is truncated (no end marker)"};
  if (w <= 0 || h <= 0 || w > max_pixels / h)  // w * h > max_pixels, without overflowing
    return {422, "too_many_pixels",
            "the image header says " + std::to_string(w) + "x" + std::to_string(h) + "; at most " +
                std::to_string(max_pixels) + " pixels are accepted"};
  return {};
}

}  // namespace jaguar
