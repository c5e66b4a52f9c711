// Fuzz target: bytes from the network as the server takes them. A request is parsed with the
// server's limits (host/http.hpp: framing, headers, chunked bodies), its query and
// multipart form decoded, and its body sniffed and, when its header allows, decoded as an
// image (host/image_check.hpp, then recognition/frame_decode.hpp as the recognizer does).
// libFuzzer drives it in the clang build (scripts/fuzz.sh); replay_main.cpp replays the corpus
// in the normal build.
#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <string_view>

#include "host/http.hpp"
#include "host/image_check.hpp"
#include "recognition/frame_decode.hpp"

namespace {

// Decoding is the recognizer's (OpenCV's, reduced for a large JPEG); it is fed what the server
// would feed it, at a size that keeps a run fast (the server's own limit is --max-pixels), and
// a cap under it, so that the reduced decodes run too.
constexpr int64_t kMaxPixels = 512 * 512;
constexpr int64_t kFramePixels = 64 * 64;

void image(std::span<const uint8_t> body) {
  if (jaguar::checkImageBody(body, kMaxPixels)) return;
  try {
    (void)jaguar::decodeFrame(body, kFramePixels);
  } catch (const std::invalid_argument&) {  // the recognizer's answer to this is a 400
  }
}

std::span<const uint8_t> bytesOf(std::string_view s) { return {reinterpret_cast<const uint8_t*>(s.data()), s.size()}; }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  jaguar::http::Limits limits;
  limits.max_body_bytes = 1 << 20;
  size_t at = 0;
  for (int requests = 0; requests < 4 && at < input.size(); ++requests) {  // pipelined ones too
    const jaguar::http::Parsed p = jaguar::http::parseRequest(input.substr(at), limits);
    if (p.status != 0 || p.consumed == 0) break;
    at += p.consumed;
    const jaguar::http::Request& r = p.request;
    (void)r.header("Authorization");
    (void)r.param("k");
    if (auto form = jaguar::http::parseMultipart(r.header("Content-Type"), r.body)) {
      for (const jaguar::http::FormPart& part : *form)
        if (part.name == "image") image(bytesOf(part.content));
    } else {
      image(bytesOf(r.body));
    }
  }
  // The raw bytes as a body, too: the sniffing and the form parser on their own.
  image(bytesOf(input));
  (void)jaguar::http::parseMultipart("multipart/form-data; boundary=b", input);
  return 0;
}
