// Where an image's corners lie, and where they land when the image is placed in a frame: the
// reference outlines that verification projects and that the synthetic views (jaguar-synth's
// composed frames, the reference rating's views) are rendered from. Pixel centres at integers.
#pragma once

#include <array>
#include <cmath>
#include <opencv2/core.hpp>

namespace jaguar {

/// The corners of an image's pixel area, (-0.5, -0.5) to (w - 0.5, h - 0.5), clockwise from the
/// top left (as Recognition::Match::corners).
inline std::array<cv::Point2f, 4> pixelCorners(cv::Size size) {
  const float w = float(size.width) - 0.5f, h = float(size.height) - 0.5f;
  return {cv::Point2f(-0.5f, -0.5f), cv::Point2f(w, -0.5f), cv::Point2f(w, h), cv::Point2f(-0.5f, h)};
}

/// A width x height rectangle centred on `centre`, each corner moved by `jitter` (in the
/// rectangle's own axes, clockwise from the top left), then turned by `angle` radians about
/// the centre: a view's outline in the frame, tilted and rotated.
inline std::array<cv::Point2f, 4> placedCorners(cv::Point2d centre, cv::Size2d size, double angle,
                                                const std::array<cv::Point2d, 4>& jitter) {
  const double half[4][2] = {{-0.5, -0.5}, {0.5, -0.5}, {0.5, 0.5}, {-0.5, 0.5}};
  const double c = std::cos(angle), s = std::sin(angle);
  std::array<cv::Point2f, 4> out;
  for (size_t k = 0; k < 4; ++k) {
    const double x = half[k][0] * size.width + jitter[k].x, y = half[k][1] * size.height + jitter[k].y;
    out[k] = cv::Point2f(float(centre.x + x * c - y * s), float(centre.y + x * s + y * c));
  }
  return out;
}

}  // namespace jaguar
