// A client's frame from its JPEG or PNG bytes, decoded as SIFT uses it: grey, and a JPEG far over
// the frame size cap decoded at a fraction of its size by libjpeg's scaled inverse DCT, which
// costs a fraction of a full decode (docs/performance.md, "Decoding large frames").
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <span>

namespace jaguar {

struct DecodedFrame {
  /// 8-bit grey: the frame, or the frame reduced `reduction` times in each direction.
  cv::Mat image;
  /// The frame's own size in pixels (after its EXIF orientation, as OpenCV applies it).
  cv::Size frame;
  int reduction = 1;  ///< 1, 2, 4 or 8
};

/// A JPEG's width and height from its header (libjpeg), before any EXIF orientation; 0 x 0 when
/// the bytes are not a JPEG or its header does not read.
cv::Size jpegSize(std::span<const uint8_t> bytes);

/// Decodes `bytes` to grey. A JPEG whose width and height are multiples of a reduction r (8, 4
/// or 2, the largest that fits) and whose reduced size still has at least `max_pixels` pixels
/// is decoded reduced by r: downscaling it to `max_pixels` from there loses nothing that the cap
/// keeps. Throws std::invalid_argument for bytes that do not decode.
DecodedFrame decodeFrame(std::span<const uint8_t> bytes, int64_t max_pixels);

}  // namespace jaguar
