// A client's frame from its bytes: what the header says before any decoding (format, size,
// whether the file is whole: the server's checks, host/image_check.hpp), and the decode as SIFT
// uses it: grey, and a JPEG far over the frame size cap decoded at a fraction of its size by
// libjpeg's scaled inverse DCT, which costs a fraction of a full decode (docs/performance.md,
// "Decoding large frames").
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <span>

namespace jaguar {

/// Width and height from a JPEG (SOF marker), PNG (IHDR) or WebP (VP8, VP8L or VP8X chunk)
/// header, without decoding; false when the bytes are none of them or the header is cut short.
bool imageDimensions(std::span<const uint8_t> bytes, int64_t& width, int64_t& height);

/// Whether a JPEG ends with its end-of-image marker, a PNG with its IEND chunk (within a little
/// trailing padding) and a WebP holds the length its RIFF header says: decoders fill a
/// truncated image with grey rather than fail.
bool looksComplete(std::span<const uint8_t> bytes);

/// Whether the bytes start as a JPEG does (its start-of-image marker).
bool isJpeg(std::span<const uint8_t> bytes);

struct DecodedFrame {
  /// 8-bit grey: the frame, or the frame reduced `reduction` times in each direction.
  cv::Mat image;
  /// The frame's own size in pixels (after its EXIF orientation, as OpenCV applies it).
  cv::Size frame;
  int reduction = 1;  ///< 1, 2, 4 or 8
};

/// Decodes `bytes` to grey. A JPEG whose width and height are multiples of a reduction r (8, 4
/// or 2, the largest that fits) and whose reduced size still has at least `max_pixels` pixels
/// is decoded reduced by r: downscaling it to `max_pixels` from there loses nothing that the cap
/// keeps. Throws std::invalid_argument for bytes that do not decode.
DecodedFrame decodeFrame(std::span<const uint8_t> bytes, int64_t max_pixels);

}  // namespace jaguar
