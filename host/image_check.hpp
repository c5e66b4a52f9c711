// What the server checks of an image body before it decodes it: the format and its size from
// the header alone, and that the file is whole (recognition/frame_decode.hpp reads them).
#pragma once

#include <cstdint>
#include <span>
#include <string>

namespace jaguar {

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
