// What the server checks of an image body before it decodes it: the format and its size from
// the header alone, and that the file is whole.
#pragma once

#include <cstdint>
#include <span>
#include <string>

namespace jaguar {

/// Width and height from a JPEG (SOF marker), PNG (IHDR) or WebP (VP8, VP8L or VP8X chunk)
/// header, without decoding; false when the bytes are none of them or the header is cut short.
bool imageDimensions(std::span<const uint8_t> bytes, int64_t& width, int64_t& height);

/// Whether a JPEG ends with its end-of-image marker, a PNG with its IEND chunk (within a little
/// trailing padding) and a WebP holds the length its RIFF header says: decoders fill a
/// truncated image with grey rather than fail.
bool looksComplete(std::span<const uint8_t> bytes);

/// Why an image body is refused before decoding: an HTTP status, an error kind and a message
/// for the client; status 0 when it may be decoded.
struct ImageProblem {
  int status = 0;
  std::string kind, message;
  explicit operator bool() const { return status != 0; }
};
/// Empty, not a JPEG, PNG or WebP, truncated, or announcing more than `max_pixels` pixels.
ImageProblem checkImageBody(std::span<const uint8_t> body, int64_t max_pixels);

}  // namespace jaguar
