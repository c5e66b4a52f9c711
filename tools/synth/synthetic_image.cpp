#include "tools/synth/synthetic_image.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/image_geometry.hpp"

namespace jaguar::synth {

int64_t Rng::uniformInt(int64_t lo, int64_t hi) {
  if (lo > hi) throw std::invalid_argument("Rng::uniformInt: lo > hi");
  const uint64_t span = static_cast<uint64_t>(hi) - static_cast<uint64_t>(lo);
  if (span == std::numeric_limits<uint64_t>::max()) return static_cast<int64_t>(next());
  const uint64_t count = span + 1;
  // 2^64 mod count: raw values below it are rejected so that the accepted ones form a whole
  // number of copies of [0, count) and the modulo is unbiased.
  const uint64_t rejected_below = (0 - count) % count;
  uint64_t raw = next();
  while (raw < rejected_below) raw = next();
  return static_cast<int64_t>(static_cast<uint64_t>(lo) + raw % count);
}

double Rng::uniform01() {
  // The top 53 bits fill a double's mantissa exactly; 0x1p-53 scales them into [0, 1).
  return static_cast<double>(next() >> 11) * 0x1p-53;
}

double Rng::uniform(double lo, double hi) { return lo + (hi - lo) * uniform01(); }

int64_t Rng::normalFixed() {
  // Twelve uniforms on [0, 65535] have mean 12 * 32767.5 and variance 12 * (65536^2 - 1) / 12,
  // i.e. a standard deviation of 65536 to within 1e-10. Three engine outputs give 12 such values.
  int64_t sum = 0;
  for (int word = 0; word < 3; ++word) {
    const uint64_t raw = next();
    for (int part = 0; part < 4; ++part) sum += static_cast<int64_t>((raw >> (16 * part)) & 0xffff);
  }
  return sum - 393210;  // 12 * 32767.5
}

double Rng::normal() { return static_cast<double>(normalFixed()) * 0x1p-16; }

namespace {

constexpr int kBackgroundGrey = 128;

// Distinct streams per purpose, so that a texture, a warp and a degradation that share a user
// seed do not draw correlated numbers (e.g. the query's noise repeating the reference's).
enum class Stream : uint64_t { Texture = 1, Warp = 2, Degradation = 3 };

uint64_t streamSeed(uint64_t seed, Stream stream) {
  // splitmix64's finaliser: a bijective mix, so distinct (seed, stream) pairs stay distinct.
  uint64_t z = seed + 0x9e3779b97f4a7c15ull * (static_cast<uint64_t>(stream) + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

void require(bool condition, const std::string& message) {
  if (!condition) throw std::invalid_argument(message);
}

int randomInt(Rng& rng, int lo, int hi) { return static_cast<int>(rng.uniformInt(lo, hi)); }

// Each channel drawn in its own statement: the evaluation order of function arguments is
// unspecified, and the image must not depend on the compiler's choice.
cv::Scalar randomColour(Rng& rng) {
  const int blue = randomInt(rng, 0, 255);
  const int green = randomInt(rng, 0, 255);
  const int red = randomInt(rng, 0, 255);
  return cv::Scalar(blue, green, red);
}

cv::Point randomOffset(Rng& rng, cv::Point centre, int reach) {
  const int dx = randomInt(rng, -reach, reach);
  const int dy = randomInt(rng, -reach, reach);
  return centre + cv::Point(dx, dy);
}

// Adds noise in integer fixed point: normalFixed() has 2^16 per sigma and sigma is quantised to
// 1/256 grey level, so the product has 2^24 per grey level and rounds with a shift. No floating
// point is involved, so no FMA contraction or rounding mode can change a pixel.
void addGaussianNoise(cv::Mat& image, double sigma, Rng& rng) {
  const int64_t sigma_256ths = std::llround(sigma * 256.0);
  if (sigma_256ths == 0) return;
  const int values_per_row = image.cols * image.channels();
  for (int y = 0; y < image.rows; ++y) {
    uchar* row = image.ptr<uchar>(y);
    for (int i = 0; i < values_per_row; ++i) {
      const int64_t delta = rng.normalFixed() * sigma_256ths;
      const int64_t grey_levels = (delta + (int64_t{1} << 23)) >> 24;  // round half up
      row[i] = cv::saturate_cast<uchar>(row[i] + grey_levels);
    }
  }
}

// Bilinear blend of four random corner colours, in exact integer arithmetic.
void fillGradient(cv::Mat& image, Rng& rng) {
  std::array<cv::Scalar, 4> corners;  // top-left, top-right, bottom-left, bottom-right
  for (cv::Scalar& corner : corners) corner = randomColour(rng);
  const int64_t span_x = std::max(image.cols - 1, 1);
  const int64_t span_y = std::max(image.rows - 1, 1);
  const int64_t denominator = span_x * span_y;
  for (int y = 0; y < image.rows; ++y) {
    auto* row = image.ptr<cv::Vec3b>(y);
    for (int x = 0; x < image.cols; ++x) {
      const int64_t weight_tl = (span_x - x) * (span_y - y);
      const int64_t weight_tr = int64_t{x} * (span_y - y);
      const int64_t weight_bl = (span_x - x) * int64_t{y};
      const int64_t weight_br = int64_t{x} * y;
      for (int channel = 0; channel < 3; ++channel) {
        const int64_t numerator = weight_tl * static_cast<int64_t>(corners[0][channel]) +
                                  weight_tr * static_cast<int64_t>(corners[1][channel]) +
                                  weight_bl * static_cast<int64_t>(corners[2][channel]) +
                                  weight_br * static_cast<int64_t>(corners[3][channel]);
        row[x][channel] = static_cast<uchar>((numerator + denominator / 2) / denominator);
      }
    }
  }
}

enum class ShapeKind { Rectangle, Circle, Ellipse, Polygon, Line, Count };

// One random shape. Integer coordinates only: OpenCV rasterises them in fixed point, so the
// result does not depend on the platform's floating point.
void drawRandomShape(cv::Mat& image, Rng& rng) {
  // Sizes skewed toward small (quadratic in a uniform) so that every scale has features and the
  // few big shapes do not cover all the small ones.
  const int min_size = 4;
  const int max_size = std::max(min_size, std::min(image.cols, image.rows) / 3);
  const int64_t size_draw = rng.uniformInt(0, 1000);
  const int size = min_size + static_cast<int>((max_size - min_size) * size_draw * size_draw / 1000000);
  const int centre_x = randomInt(rng, 0, image.cols - 1);
  const int centre_y = randomInt(rng, 0, image.rows - 1);
  const cv::Point centre(centre_x, centre_y);
  const cv::Scalar colour = randomColour(rng);
  const bool filled = randomInt(rng, 0, 1) == 1;
  const int outline = randomInt(rng, 1, 3);
  const int thickness = filled ? cv::FILLED : outline;
  const auto kind = static_cast<ShapeKind>(randomInt(rng, 0, static_cast<int>(ShapeKind::Count) - 1));
  const int half = std::max(size / 2, 2);
  switch (kind) {
    case ShapeKind::Rectangle: {
      const int half_width = randomInt(rng, std::max(half / 3, 1), half);
      const int half_height = randomInt(rng, std::max(half / 3, 1), half);
      const cv::Point corner_offset(half_width, half_height);
      cv::rectangle(image, centre - corner_offset, centre + corner_offset, colour, thickness, cv::LINE_AA);
      break;
    }
    case ShapeKind::Circle:
      cv::circle(image, centre, half, colour, thickness, cv::LINE_AA);
      break;
    case ShapeKind::Ellipse: {
      const int minor_axis = randomInt(rng, std::max(half / 3, 1), half);
      const int angle_deg = randomInt(rng, 0, 179);  // whole degrees: OpenCV rounds them anyway
      cv::ellipse(image, centre, cv::Size(half, minor_axis), angle_deg, 0, 360, colour, thickness,
                  cv::LINE_AA);
      break;
    }
    case ShapeKind::Polygon: {
      // Vertices at random inside a box, so some polygons self-intersect into star shapes with
      // many acute corners.
      const int vertex_count = randomInt(rng, 3, 7);
      std::vector<cv::Point> vertices;
      for (int i = 0; i < vertex_count; ++i) vertices.push_back(randomOffset(rng, centre, half));
      if (filled) {
        cv::fillPoly(image, std::vector<std::vector<cv::Point>>{vertices}, colour, cv::LINE_AA);
      } else {
        cv::polylines(image, vertices, true, colour, outline, cv::LINE_AA);
      }
      break;
    }
    case ShapeKind::Line:
    case ShapeKind::Count: {  // Count is never drawn; listed so that the switch is exhaustive
      const cv::Point start = randomOffset(rng, centre, half);
      const cv::Point end = randomOffset(rng, centre, half);
      cv::line(image, start, end, colour, outline + (filled ? 1 : 0), cv::LINE_AA);
      break;
    }
  }
}

void drawRandomText(cv::Mat& image, Rng& rng) {
  static constexpr std::string_view kAlphabet = "ABCDEFGHJKLMNPQRSTUVWXYZabcdefghijkmnopqrstuvwxyz0123456789";
  static constexpr std::array kFonts = {cv::FONT_HERSHEY_SIMPLEX,        cv::FONT_HERSHEY_PLAIN,
                                        cv::FONT_HERSHEY_DUPLEX,         cv::FONT_HERSHEY_COMPLEX,
                                        cv::FONT_HERSHEY_TRIPLEX,        cv::FONT_HERSHEY_COMPLEX_SMALL,
                                        cv::FONT_HERSHEY_SCRIPT_SIMPLEX, cv::FONT_HERSHEY_SCRIPT_COMPLEX};
  const int length = randomInt(rng, 3, 12);
  std::string text;
  for (int i = 0; i < length; ++i) {
    text += kAlphabet[static_cast<size_t>(randomInt(rng, 0, static_cast<int>(kAlphabet.size()) - 1))];
  }
  int font = kFonts[static_cast<size_t>(randomInt(rng, 0, static_cast<int>(kFonts.size()) - 1))];
  if (randomInt(rng, 0, 3) == 0) font |= cv::FONT_ITALIC;
  // A scale in tenths: k / 10.0 is one correctly rounded division, the same everywhere.
  const double scale = randomInt(rng, 4, 16) / 10.0;
  const int thickness = randomInt(rng, 1, 2);
  const int origin_x = randomInt(rng, -image.cols / 8, image.cols / 2);
  const int origin_y = randomInt(rng, image.rows / 10, image.rows - 1);
  const cv::Scalar colour = randomColour(rng);
  cv::putText(image, text, cv::Point(origin_x, origin_y), font, scale, colour, thickness, cv::LINE_AA);
}

// The cv::cvtColor code taking `from` channels to `to` channels, or -1 when there is none.
int channelConversionCode(int from, int to) {
  if (from == 1 && to == 3) return cv::COLOR_GRAY2BGR;
  if (from == 1 && to == 4) return cv::COLOR_GRAY2BGRA;
  if (from == 3 && to == 1) return cv::COLOR_BGR2GRAY;
  if (from == 3 && to == 4) return cv::COLOR_BGR2BGRA;
  if (from == 4 && to == 1) return cv::COLOR_BGRA2GRAY;
  if (from == 4 && to == 3) return cv::COLOR_BGRA2BGR;
  return -1;
}

cv::Mat convertChannels(const cv::Mat& image, int channels) {
  if (image.channels() == channels) return image;
  const int code = channelConversionCode(image.channels(), channels);
  require(code >= 0, "warpImage: cannot convert a " + std::to_string(image.channels()) +
                         "-channel background to " + std::to_string(channels) + " channels");
  cv::Mat converted;
  cv::cvtColor(image, converted, code);
  return converted;
}

cv::Matx33d translation(double dx, double dy) { return {1, 0, dx, 0, 1, dy, 0, 0, 1}; }

cv::Point2d centreOf(cv::Size size) { return {(size.width - 1) / 2.0, (size.height - 1) / 2.0}; }

// Same sign convention as cv::getRotationMatrix2D: positive angles turn counter-clockwise on
// screen (y points down).
cv::Matx33d rotationScale(double angle_deg, double scale) {
  const double angle_rad = angle_deg * std::numbers::pi / 180.0;
  const double a = scale * std::cos(angle_rad);
  const double b = scale * std::sin(angle_rad);
  return {a, b, 0, -b, a, 0, 0, 0, 1};
}

}  // namespace

cv::Mat makeTexturedImage(const TextureOptions& options) {
  require(options.width > 0 && options.height > 0, "makeTexturedImage: size must be positive");
  require(options.shapes >= 0 && options.text_lines >= 0,
          "makeTexturedImage: shape and text counts must not be negative");
  require(std::isfinite(options.noise_sigma) && options.noise_sigma >= 0 && options.noise_sigma <= 1000,
          "makeTexturedImage: noise_sigma must be in [0, 1000]");
  Rng rng(streamSeed(options.seed, Stream::Texture));
  cv::Mat image(options.height, options.width, CV_8UC3);
  if (options.gradient_background) {
    fillGradient(image, rng);
  } else {
    image.setTo(randomColour(rng));
  }
  for (int i = 0; i < options.shapes; ++i) drawRandomShape(image, rng);
  // Text last, so that titles stay legible (and corner-rich) on top of the shapes.
  for (int i = 0; i < options.text_lines; ++i) drawRandomText(image, rng);
  addGaussianNoise(image, options.noise_sigma, rng);
  return image;
}

cv::Matx33d randomHomography(cv::Size src, cv::Size dst, const WarpOptions& options) {
  return randomHomography(src, dst, options, options.seed);
}

cv::Matx33d randomHomography(cv::Size src, cv::Size dst, const WarpOptions& options, uint64_t seed) {
  require(src.width > 0 && src.height > 0 && dst.width > 0 && dst.height > 0,
          "randomHomography: sizes must be positive");
  require(std::isfinite(options.max_rotation_deg) && options.max_rotation_deg >= 0,
          "randomHomography: max_rotation_deg must be finite and >= 0");
  require(std::isfinite(options.min_scale) && std::isfinite(options.max_scale) && options.min_scale > 0 &&
              options.min_scale <= options.max_scale,
          "randomHomography: need 0 < min_scale <= max_scale");
  require(options.max_perspective >= 0 && options.max_perspective < 0.9,
          "randomHomography: max_perspective must be in [0, 0.9)");
  require(options.max_translation >= 0 && options.max_translation <= 1,
          "randomHomography: max_translation must be in [0, 1]");

  Rng rng(streamSeed(seed, Stream::Warp));
  const double angle_deg = rng.uniform(-options.max_rotation_deg, options.max_rotation_deg);
  const double scale = options.min_scale * std::pow(options.max_scale / options.min_scale, rng.uniform01());
  const double tilt = options.max_perspective * rng.uniform01();
  const double tilt_direction = rng.uniform(0, 2 * std::numbers::pi);
  const double shift_x = rng.uniform(-1, 1) * options.max_translation * dst.width / 2.0;
  const double shift_y = rng.uniform(-1, 1) * options.max_translation * dst.height / 2.0;

  // Projective row (a, b) in source-centred coordinates, scaled so that a*x + b*y reaches +-tilt
  // at the farthest pixel corner: w = 1 + a*x + b*y then stays in [1 - tilt, 1 + tilt] over the
  // image. At the centre w = 1 with zero derivative of x/w, y/w, i.e. the tilt's Jacobian there
  // is the identity and the centre's scale is exactly `scale`.
  const double dir_x = std::cos(tilt_direction);
  const double dir_y = std::sin(tilt_direction);
  const double reach = std::abs(dir_x) * src.width / 2.0 + std::abs(dir_y) * src.height / 2.0;
  const cv::Matx33d tilt_homography(1, 0, 0, 0, 1, 0, tilt * dir_x / reach, tilt * dir_y / reach, 1);

  const cv::Point2d src_centre = centreOf(src);
  const cv::Point2d dst_centre = centreOf(dst);
  return translation(dst_centre.x + shift_x, dst_centre.y + shift_y) * rotationScale(angle_deg, scale) *
         tilt_homography * translation(-src_centre.x, -src_centre.y);
}

cv::Matx33d similarity(cv::Size src, cv::Size dst, double angle_deg, double scale) {
  const cv::Point2d src_centre = centreOf(src);
  const cv::Point2d dst_centre = centreOf(dst);
  return translation(dst_centre.x, dst_centre.y) * rotationScale(angle_deg, scale) *
         translation(-src_centre.x, -src_centre.y);
}

cv::Mat warpImage(const cv::Mat& src, const cv::Matx33d& H, cv::Size dst, const cv::Mat& background) {
  require(!src.empty() && src.depth() == CV_8U && src.channels() <= 4,
          "warpImage: src must be a non-empty CV_8U image with 1 to 4 channels");
  require(dst.width > 0 && dst.height > 0, "warpImage: destination size must be positive");
  require(background.empty() || background.depth() == CV_8U, "warpImage: background must be CV_8U");
  const int channels = src.channels();

  // Premultiplied compositing: the source warped over a zero border is colour * coverage at the
  // edge, and the warped all-ones image is that coverage, so adding background * (1 - coverage)
  // blends the edge instead of cutting it with a staircase.
  cv::Mat src_float;
  src.convertTo(src_float, CV_32F);
  cv::Mat warped;
  cv::warpPerspective(src_float, warped, cv::Mat(H), dst, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                      cv::Scalar::all(0));
  cv::Mat coverage;
  cv::warpPerspective(cv::Mat(src.size(), CV_32F, cv::Scalar(1)), coverage, cv::Mat(H), dst, cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar::all(0));

  cv::Mat backdrop;
  if (background.empty()) {
    backdrop = cv::Mat(dst, CV_32FC(channels), cv::Scalar::all(kBackgroundGrey));
  } else {
    cv::Mat resized = convertChannels(background, channels);
    if (resized.size() != dst) {
      const bool shrinking = resized.cols > dst.width || resized.rows > dst.height;
      cv::resize(resized, resized, dst, 0, 0, shrinking ? cv::INTER_AREA : cv::INTER_LINEAR);
    }
    resized.convertTo(backdrop, CV_32F);
  }

  cv::Mat uncovered = 1.0 - coverage;
  cv::Mat uncovered_per_channel;
  cv::merge(std::vector<cv::Mat>(static_cast<size_t>(channels), uncovered), uncovered_per_channel);
  cv::Mat composite = warped + backdrop.mul(uncovered_per_channel);
  cv::Mat result;
  composite.convertTo(result, src.type());
  return result;
}

cv::Mat degrade(const cv::Mat& img, const Degradation& degradation) {
  require(!img.empty() && (img.type() == CV_8UC1 || img.type() == CV_8UC3),
          "degrade: image must be CV_8UC1 or CV_8UC3");
  require(std::isfinite(degradation.blur_sigma) && degradation.blur_sigma >= 0,
          "degrade: blur_sigma must be finite and >= 0");
  require(std::isfinite(degradation.noise_sigma) && degradation.noise_sigma >= 0 &&
              degradation.noise_sigma <= 1000,
          "degrade: noise_sigma must be in [0, 1000]");
  require(std::isfinite(degradation.gain) && std::isfinite(degradation.bias),
          "degrade: gain and bias must be finite");
  require(degradation.jpeg_quality >= 0 && degradation.jpeg_quality <= 100,
          "degrade: jpeg_quality must be in [0, 100]");

  cv::Mat out;
  if (degradation.gain != 1.0 || degradation.bias != 0.0) {
    img.convertTo(out, -1, degradation.gain, degradation.bias);
  } else {
    out = img.clone();
  }
  if (degradation.blur_sigma > 0) {
    cv::GaussianBlur(out, out, cv::Size(), degradation.blur_sigma, degradation.blur_sigma,
                     cv::BORDER_REFLECT_101);
  }
  if (degradation.noise_sigma > 0) {
    Rng rng(streamSeed(degradation.seed, Stream::Degradation));
    addGaussianNoise(out, degradation.noise_sigma, rng);
  }
  if (degradation.jpeg_quality > 0) {
    std::vector<uchar> encoded;
    const std::vector<int> parameters = {cv::IMWRITE_JPEG_QUALITY, degradation.jpeg_quality};
    if (!cv::imencode(".jpg", out, encoded, parameters)) {
      throw std::runtime_error("degrade: JPEG encoding failed");
    }
    out = cv::imdecode(encoded, cv::IMREAD_UNCHANGED);
    if (out.empty()) throw std::runtime_error("degrade: JPEG decoding failed");
  }
  return out;
}

WarpedPair makeWarpedPair(const TextureOptions& texture, const WarpOptions& warp,
                          const Degradation& degradation) {
  WarpedPair pair;
  pair.reference = makeTexturedImage(texture);
  const cv::Size query_size(warp.out_width > 0 ? warp.out_width : texture.width,
                            warp.out_height > 0 ? warp.out_height : texture.height);
  pair.H = randomHomography(pair.reference.size(), query_size, warp);
  pair.query = degrade(warpImage(pair.reference, pair.H, query_size), degradation);
  return pair;
}

cv::Point2d applyHomography(const cv::Matx33d& H, cv::Point2d p) {
  const double w = H(2, 0) * p.x + H(2, 1) * p.y + H(2, 2);
  return {(H(0, 0) * p.x + H(0, 1) * p.y + H(0, 2)) / w, (H(1, 0) * p.x + H(1, 1) * p.y + H(1, 2)) / w};
}

cv::Mat toGray(const cv::Mat& bgr) {
  require(!bgr.empty() && bgr.depth() == CV_8U &&
              (bgr.channels() == 1 || bgr.channels() == 3 || bgr.channels() == 4),
          "toGray: image must be CV_8U with 1, 3 or 4 channels");
  if (bgr.channels() == 1) return bgr.clone();
  cv::Mat gray;
  cv::cvtColor(bgr, gray, bgr.channels() == 3 ? cv::COLOR_BGR2GRAY : cv::COLOR_BGRA2GRAY);
  return gray;
}

}  // namespace jaguar::synth

namespace jaguar::synth {

ComposedFrame composeFrame(const std::vector<cv::Mat>& objects, const cv::Mat& background,
                           const ComposeOptions& options, uint64_t seed) {
  if (objects.empty()) throw std::invalid_argument("composeFrame: no objects");
  if (options.size.width < 16 || options.size.height < 16 || options.overlap < 0 || options.max_tilt < 0)
    throw std::invalid_argument("composeFrame: bad options");
  Rng rng(seed);
  const int n = int(objects.size());
  // Columns and rows of the grid: cells as near the objects' (portrait, 3:4) shape as can be.
  int cols = 1;
  double best = 1e9;
  for (int c = 1; c <= n; ++c) {
    const int rows = (n + c - 1) / c;
    const double cell = (double(options.size.width) / c) / (double(options.size.height) / rows);
    const double miss = std::abs(std::log(cell / 0.75)) + 0.05 * (c * rows - n);
    if (miss < best) {
      best = miss;
      cols = c;
    }
  }
  const double cw = double(options.size.width) / cols,
               ch = double(options.size.height) / ((n + cols - 1) / cols);
  ComposedFrame out;
  out.image = background.empty() ? cv::Mat(options.size, CV_8UC3, cv::Scalar::all(128)) : cv::Mat();
  if (!background.empty()) cv::resize(background, out.image, options.size, 0, 0, cv::INTER_AREA);
  for (int i = 0; i < n; ++i) {
    const cv::Mat& o = objects[size_t(i)];
    if (o.empty() || o.type() != CV_8UC3)
      throw std::invalid_argument("composeFrame: objects must be CV_8UC3");
    const double cx = (i % cols + 0.5) * cw, cy = (i / cols + 0.5) * ch;
    // The object's size: 70-95% of the cell, grown by the overlap, aspect kept.
    const double fill = rng.uniform(0.7, 0.95) * (1 + options.overlap);
    const double s = fill * std::min(cw / o.cols, ch / o.rows);
    const double angle = rng.uniform(-1, 1) * options.max_rotation_deg * std::numbers::pi / 180;
    const double w = o.cols * s, h = o.rows * s;
    // The centre moved within what the cell leaves free.
    const double ox = cx + rng.uniform(-0.5, 0.5) * std::max(0.0, cw - w) * 0.5,
                 oy = cy + rng.uniform(-0.5, 0.5) * std::max(0.0, ch - h) * 0.5;
    std::array<cv::Point2d, 4> jitter;  // the tilt
    for (cv::Point2d& j : jitter)
      j = {rng.uniform(-1, 1) * options.max_tilt * w, rng.uniform(-1, 1) * options.max_tilt * h};
    const auto src = pixelCorners(o.size());
    const auto dst = placedCorners({ox, oy}, {w, h}, angle, jitter);
    const cv::Matx33d H(cv::getPerspectiveTransform(src.data(), dst.data()));
    out.image = warpImage(o, H, options.size, out.image);
    out.H.push_back(H);
  }
  out.image = degrade(out.image, options.degradation);
  return out;
}

}  // namespace jaguar::synth
