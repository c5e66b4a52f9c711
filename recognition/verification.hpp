// Template matching's checks beyond the ratio test and RANSAC (homographies map reference
// pixels to frame pixels).
//
// A view's plausibility: a camera sees a flat object in front of it as a convex quadrilateral,
// not mirrored. RANSAC's homography from a handful of accidental matches (shared fonts or
// shapes of another cover) often folds the reference over itself or flips it, which no photo
// does.
//
// Guided matching: given a homography from a first verification (2-NN + ratio test + RANSAC)
// that fell short of the inliers an answer needs, pair the frame's keypoints with the
// reference keypoints that the homography projects next to them, by descriptor distance alone.
// The ratio test against the whole reference drops true matches whose second neighbour lies
// elsewhere on the object (repeated texture, the tilted views' copies of a point); near the
// projection that competition is gone, so a candidate that is really the frame's object gains
// many inliers and an unrelated one, whose homography points at unrelated texture, few.
#pragma once

#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "pipeline/features.hpp"

namespace jaguar {

struct GuidedMatchOptions {
  /// A reference keypoint projected by the homography and a frame keypoint pair up when they
  /// lie at most this far apart (frame pixels).
  float radius_px = 6.0f;
  /// ... and their descriptors (OpenCV's scale, unit norm x 512) at most this far apart in L2.
  /// 250, as the checked votes (CheckedVoteOptions::max_distance): true SIFT matches mostly
  /// lie below 250, unrelated pairs around 400.
  float max_distance = 250.0f;

  /// Throws std::invalid_argument for a radius or distance that is not positive.
  void check() const;
};

/// Whether `homography` maps a width x height reference (pixel centres at integers, corners
/// at -0.5 and width - 0.5, height - 0.5) onto a plausible view: its four corners in front of
/// the camera (w > 0), and their image a convex quadrilateral with the reference's winding
/// (not mirrored). False for a singular or non-finite homography.
bool plausibleView(const cv::Matx33d& homography, int width, int height);

/// Cells of a 4 x 4 grid over a width x height reference that hold the reference keypoint
/// (trainIdx) of at least one inlier: matches[i] with mask[i] != 0 (as cv::findHomography sets
/// it). Inliers packed in a few cells are a word or a shape that another cover shares; a view
/// of the reference itself spreads them.
int inlierCells(const std::vector<cv::DMatch>& matches, const std::vector<uchar>& mask,
                std::span<const Keypoint> reference, int width, int height);

/// mask[i] = 1 where `homography` takes matches[i]'s reference keypoint (trainIdx) within
/// max_px of its frame keypoint (queryIdx), as cv::findHomography's inlier mask.
std::vector<uchar> reprojectionInliers(const cv::Matx33d& homography, const std::vector<cv::DMatch>& matches,
                                       std::span<const Keypoint> reference, std::span<const Keypoint> frame,
                                       double max_px);

/// The pairs (queryIdx: frame keypoint, trainIdx: reference keypoint, distance: L2 between
/// their descriptors) within opt.radius_px of reference keypoint trainIdx projected by
/// `homography` (reference pixels -> frame pixels) and within opt.max_distance, one-to-one:
/// the nearest descriptors first, each keypoint in at most one pair. Frame descriptors CV_32F
/// or CV_8U (N x 128), reference descriptors likewise. Ordered by queryIdx.
std::vector<cv::DMatch> guidedMatches(std::span<const Keypoint> frame, const cv::Mat& frame_descriptors,
                                      std::span<const Keypoint> reference,
                                      const cv::Mat& reference_descriptors, const cv::Matx33d& homography,
                                      const GuidedMatchOptions& opt = {});

}  // namespace jaguar
