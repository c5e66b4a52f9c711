#include "recognition/frame_decode.hpp"

#include <csetjmp>
#include <cstdio>  // jpeglib.h needs FILE declared
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

#include <jpeglib.h>

namespace jaguar {
namespace {

// libjpeg reports errors through error_exit, which must not return: back to jpegSize's setjmp.
struct HeaderError {
  jpeg_error_mgr manager;
  std::jmp_buf back;
};

[[noreturn]] void leaveHeader(j_common_ptr info) {
  std::longjmp(reinterpret_cast<HeaderError*>(info->err)->back, 1);
}

void quiet(j_common_ptr) {}  // warnings about the client's bytes are not the server log's

}  // namespace

cv::Size jpegSize(std::span<const uint8_t> bytes) {
  if (bytes.size() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8) return {};
  // Only plain C objects live here: longjmp skips no destructor.
  jpeg_decompress_struct info;
  HeaderError error;
  info.err = jpeg_std_error(&error.manager);
  error.manager.error_exit = leaveHeader;
  error.manager.output_message = quiet;
  if (setjmp(error.back)) {
    jpeg_destroy_decompress(&info);
    return {};
  }
  jpeg_create_decompress(&info);
  jpeg_mem_src(&info, bytes.data(), static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&info, TRUE);
  const cv::Size size(int(info.image_width), int(info.image_height));
  jpeg_destroy_decompress(&info);
  return size;
}

DecodedFrame decodeFrame(std::span<const uint8_t> bytes, int64_t max_pixels) {
  DecodedFrame d;
  const cv::Size full = jpegSize(bytes);
  for (const int r : {8, 4, 2})
    if (full.width % r == 0 && full.height % r == 0 &&
        int64_t(full.width / r) * (full.height / r) >= max_pixels) {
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
