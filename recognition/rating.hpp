// How recognisable a reference image is before it is added (jaguar-index rate, the add
// endpoint's answer): the share of simulated phone views of it that a recognition would confirm,
// and the existing references it is too close to.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "pipeline/features.hpp"

namespace jaguar {

class Recognizer;

struct RatingOptions {
  /// The phone's frame the views are rendered into.
  cv::Size frame{400, 533};
  /// The reference's share of the frame's area in the views, large to small, and views of each.
  std::vector<double> areas = {0.5, 0.25, 0.12};
  int views_per_area = 2;
  /// A view counts fully with 2 x this many correct matches (verification's min_inliers).
  int min_inliers = 20;
  uint64_t seed = 1;
};

struct Rating {
  /// 0-100: the mean over the views of min(1, correct matches / (2 x min_inliers)).
  int score = 0;
  int features = 0;  ///< of the reference itself
  /// Per view, in RatingOptions order: ratio-test matches to the reference that the view's true
  /// homography confirms within 3 px.
  std::vector<int> correct;
};

/// Renders the views (tilted up to 8% a corner, rotated up to 15 degrees, on grey, with a
/// camera's exposure, defocus, noise and JPEG), extracts each with `extractor` and matches it to
/// the reference's own features. Deterministic for a seed. Throws std::invalid_argument for an
/// empty image.
Rating rateReference(const cv::Mat& image, FeatureExtractor& extractor, const RatingOptions& options = {});

/// An existing reference the image is too close to: verification confirms it on the image.
struct SimilarReference {
  std::string id;
  int inliers = 0;
  /// inliers / the image's features: near 1 for the same picture; a few hundredths for a shared
  /// banner or logo, which still answers for the other on a frame that shows little else.
  double share = 0;
};

/// The references of `recognizer`'s database other than `self_id` that verification confirms on
/// `image` itself (at least min_inliers inliers), most inliers first: duplicates and near
/// duplicates, which would answer for one another.
std::vector<SimilarReference> similarReferences(Recognizer& recognizer, const cv::Mat& image,
                                                const std::string& self_id = {});

}  // namespace jaguar
