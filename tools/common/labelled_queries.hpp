// Query photos with the reference each shows: what the evaluation and load-test programs read.
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace jaguar::tools {

struct LabelledQuery {
  std::string path;       ///< the image file
  std::string reference;  ///< the index id it shows; empty: none (not in the index)
  /// The reference's corners (top-left, top-right, bottom-right, bottom-left) in the photo's
  /// pixels, when the CSV has them (jaguar-synth's columns x0,y0,...,x3,y3).
  std::optional<std::array<cv::Point2d, 4>> corners;
};

/// A CSV with the columns query,reference or query,reference,x0,y0,x1,y1,x2,y2,x3,y3 (header optional; query
/// paths relative to the CSV's folder; reference = an index id or "none"), or image files and folders
/// (searched recursively, unlabelled: reference empty and `labelled` false). Throws std::invalid_argument for
/// a missing file or a malformed CSV.
std::vector<LabelledQuery> readQueries(const std::vector<std::string>& csv_or_images, bool& labelled);

/// A query size in the paper's sense (200x267, 300x400, 400x533): a pixel count.
struct Resolution {
  int width = 0, height = 0;
  std::string name() const { return std::to_string(width) + "x" + std::to_string(height); }
};

/// "200x267,300x400": throws std::invalid_argument naming a bad item.
std::vector<Resolution> parseResolutions(const std::string& list);

/// The photo resized so that its pixel count is the resolution's, keeping its aspect ratio
/// (the paper's convention: 400x533 means 213,200 pixels); sx, sy: the scale factors applied.
cv::Mat resizeToPixels(const cv::Mat& image, const Resolution& resolution, double& sx, double& sy);

}  // namespace jaguar::tools
