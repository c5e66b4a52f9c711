#include "host/image_check.hpp"

#include "recognition/frame_decode.hpp"

namespace jaguar {

ImageProblem checkImageBody(std::span<const uint8_t> body, int64_t max_pixels) {
  int64_t w = 0, h = 0;
  if (body.empty()) return {400, "empty_body", "the body must be a JPEG, PNG or WebP image"};
  if (!imageDimensions(body, w, h)) return {400, "not_an_image", "the body is not a JPEG, PNG or WebP image"};
  if (!looksComplete(body)) return {400, "truncated_image", "the image is truncated (no end marker)"};
  const std::string says = "the image header says " + std::to_string(w) + "x" + std::to_string(h);
  if (w <= 0 || h <= 0) return {400, "bad_image", says + ": no pixels"};
  if (w > max_pixels / h)  // w * h > max_pixels, without overflowing
    return {422, "too_many_pixels", says + "; at most " + std::to_string(max_pixels) + " pixels are accepted"};
  return {};
}

}  // namespace jaguar
