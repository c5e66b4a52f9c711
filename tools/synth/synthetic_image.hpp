// Deterministic synthetic test images: a textured "book cover" and warped, degraded copies of it
// under a known homography, for feature repeatability, matching and RANSAC tests.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <random>

namespace jaguar::synth {

/// Portable random numbers. Every value is derived from std::mt19937_64's raw output (whose
/// sequence the standard fixes) with integer arithmetic, so a seed gives the same numbers with
/// every standard library; std::uniform_*_distribution and std::normal_distribution are
/// implementation-defined and differ between libstdc++, libc++ and MSVC.
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}

  /// The next raw 64-bit engine output.
  uint64_t next() { return engine_(); }
  /// Uniform integer in [lo, hi], both inclusive; unbiased (rejection sampling). Throws
  /// std::invalid_argument when lo > hi.
  int64_t uniformInt(int64_t lo, int64_t hi);
  /// Uniform double in [0, 1) with 53 random bits.
  double uniform01();
  /// Uniform double in [lo, hi).
  double uniform(double lo, double hi);
  /// Approximately standard normal, as a fixed-point integer with 65536 = one standard deviation.
  /// Irwin-Hall sum of twelve 16-bit uniforms: exact integer arithmetic, no libm call, so it is
  /// bit-identical everywhere; the tails are cut at +-6 sigma, irrelevant for image noise.
  int64_t normalFixed();
  /// normalFixed() as a double: mean 0, variance 1.
  double normal();

 private:
  std::mt19937_64 engine_;
};

struct TextureOptions {
  /// 375x500 is the book-cover size used in the paper's image set.
  int width = 375;
  int height = 500;
  /// Any value; equal options give byte-identical images.
  uint64_t seed = 1;
  /// Filled and outlined rectangles, circles, ellipses, polygons and lines at random positions,
  /// colours and sizes (4 px to a third of the image): 60 gives a few hundred SIFT keypoints on
  /// 375x500, enough for matching and RANSAC tests without the image turning into clutter.
  int shapes = 60;
  /// Random strings drawn with several Hershey fonts and sizes: text gives dense, high-frequency
  /// corners like a real book cover's title and blurb.
  int text_lines = 4;
  /// A smooth bilinear colour gradient instead of a flat colour, so that large uniform regions
  /// still change under a gain/bias change and are not perfectly flat.
  bool gradient_background = true;
  /// Additive Gaussian noise in grey levels (quantised to 1/256): 3 gives fine texture inside
  /// flat regions without creating many keypoints of its own.
  double noise_sigma = 3.0;
};

/// A CV_8UC3 BGR textured image. Fully determined by the options: only integer arithmetic and
/// OpenCV's integer rasteriser are involved, so it is byte-identical on every platform (for a
/// given OpenCV version, whose drawing code fixes the rasterisation). Throws std::invalid_argument
/// for a non-positive size or negative counts or sigma.
cv::Mat makeTexturedImage(const TextureOptions& options);

struct WarpOptions {
  /// In-plane rotation drawn uniformly from [-max_rotation_deg, max_rotation_deg]: 180 covers
  /// every orientation, which rotation-invariant descriptors must handle.
  double max_rotation_deg = 180.0;
  /// Scale drawn log-uniformly from [min_scale, max_scale] (so 0.5x and 2x are equally likely):
  /// one octave each way is the range over which SIFT repeatability is usually reported.
  double min_scale = 0.5;
  double max_scale = 2.0;
  /// Out-of-plane tilt strength t, drawn uniformly from [0, max_perspective] in a random
  /// direction: the source corner farthest along the direction moves toward the centre by the
  /// factor 1/(1+t) and the opposite one away by 1/(1-t); 0.3 makes the near edge up to 1.86x as
  /// long as the far one. Must be below 0.9 so that the whole image stays in front of the camera.
  double max_perspective = 0.3;
  /// The source centre lands up to this fraction of the destination half-size away from the
  /// destination centre, per axis; 0 centres it exactly, which keeps the most of it in frame.
  double max_translation = 0.0;
  /// Destination size; 0 = same as the source (used by makeWarpedPair).
  int out_width = 0;
  int out_height = 0;
  /// Seed of the homography drawn by makeWarpedPair and randomHomography(src, dst, options).
  uint64_t seed = 1;
};

/// A random homography mapping source pixel coordinates (OpenCV convention: pixel centres at
/// integers) to destination coordinates: rotation and scale about the source centre, a tilt whose
/// Jacobian at the source centre is the identity, and a move of the source centre to the
/// destination centre (plus max_translation). So the source centre maps into the destination
/// frame and the Jacobian determinant there is exactly scale^2. Deterministic from the seed (the
/// angles go through libm's sin/cos/pow, so other platforms may differ in the last bits).
/// Throws std::invalid_argument for invalid options.
cv::Matx33d randomHomography(cv::Size src, cv::Size dst, const WarpOptions& options);
/// As above with an explicit seed instead of options.seed.
cv::Matx33d randomHomography(cv::Size src, cv::Size dst, const WarpOptions& options, uint64_t seed);

/// Rotation by angle_deg (positive = counter-clockwise on screen, as cv::getRotationMatrix2D)
/// and scaling by scale about the source centre, which lands on the destination centre.
cv::Matx33d similarity(cv::Size src, cv::Size dst, double angle_deg, double scale);

/// Warps src (CV_8U, 1 to 4 channels) by H (source -> destination pixels) into an image of size
/// dst with bilinear interpolation. Where the warped source does not cover the destination, the
/// background shows through: background resized to dst (converted to src's channel count), or a
/// constant grey 128 when it is empty. Coverage is blended at the warped image's edge, so the
/// boundary is anti-aliased instead of a staircase.
cv::Mat warpImage(const cv::Mat& src, const cv::Matx33d& H, cv::Size dst, const cv::Mat& background = {});

struct Degradation {
  /// Gaussian blur sigma in pixels (defocus/motion stand-in); 0 = none.
  double blur_sigma = 0.0;
  /// Additive Gaussian sensor noise in grey levels (quantised to 1/256); 0 = none.
  double noise_sigma = 0.0;
  /// Lighting change out = gain * in + bias, saturated to 0..255; 1 and 0 leave the image alone.
  double gain = 1.0;
  double bias = 0.0;
  /// 0 = no JPEG round trip, else the quality 1..100 of an encode + decode, for block artefacts.
  int jpeg_quality = 0;
  /// Seed of the noise; equal degradations of equal images give byte-identical results.
  uint64_t seed = 1;
};

/// Applies, in the order a camera would, lighting (gain/bias), blur, noise and JPEG compression.
/// img must be CV_8UC1 or CV_8UC3; the result has the same size and type. The default
/// Degradation returns an identical copy. Throws std::invalid_argument for invalid parameters.
cv::Mat degrade(const cv::Mat& img, const Degradation& degradation);

/// A textured reference image and a warped, degraded query of it.
struct WarpedPair {
  cv::Mat reference;
  cv::Mat query;
  /// Maps reference pixel coordinates to query pixel coordinates.
  cv::Matx33d H;
};

/// reference = makeTexturedImage(texture); H = randomHomography(reference size, query size, warp);
/// query = degrade(warpImage(reference, H, query size), degradation), with the grey background.
WarpedPair makeWarpedPair(const TextureOptions& texture, const WarpOptions& warp,
                          const Degradation& degradation);

struct ComposeOptions {
  cv::Size size{640, 480};
  /// How far each object reaches past its cell of the frame's grid, as a fraction of the cell:
  /// 0 keeps objects apart; 0.3 makes neighbours overlap (a later one covers an earlier one's
  /// edge).
  double overlap = 0;
  /// Perspective: each corner moved by up to this fraction of the object's size on the frame.
  double max_tilt = 0.08;
  /// In-plane rotation of each object, uniform in +-max_rotation_deg.
  double max_rotation_deg = 15;
  /// Of the whole frame, after the objects are in.
  Degradation degradation;
};

/// A frame showing several objects and where each lies.
struct ComposedFrame {
  cv::Mat image;
  /// Per object: its pixels -> the frame's.
  std::vector<cv::Matx33d> H;
};

/// Places `objects` (CV_8UC3, in order) on `background` (resized to the frame; grey when
/// empty), each in its own cell of a grid over the frame (as square as the count allows) at a
/// random size within the cell, tilt and rotation: a shelf or a wall of several references.
/// Deterministic for a seed.
ComposedFrame composeFrame(const std::vector<cv::Mat>& objects, const cv::Mat& background,
                           const ComposeOptions& options, uint64_t seed);

/// H * p in inhomogeneous coordinates.
cv::Point2d applyHomography(const cv::Matx33d& H, cv::Point2d p);

/// CV_8UC1 from CV_8UC3 BGR (OpenCV's fixed-point BT.601 weights); a CV_8UC1 input is copied.
cv::Mat toGray(const cv::Mat& bgr);

}  // namespace jaguar::synth
