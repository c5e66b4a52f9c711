#include "recognition/verification.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <optional>
#include <stdexcept>

#include "pipeline/matcher.hpp"

namespace jaguar {
namespace {

// H p, or nothing where p lies behind the camera (w <= 0) or the result is not finite.
std::optional<cv::Point2d> project(const cv::Matx33d& H, double x, double y) {
  const double w = H(2, 0) * x + H(2, 1) * y + H(2, 2);
  if (!(w > 0)) return std::nullopt;
  const cv::Point2d p((H(0, 0) * x + H(0, 1) * y + H(0, 2)) / w, (H(1, 0) * x + H(1, 1) * y + H(1, 2)) / w);
  if (!std::isfinite(p.x) || !std::isfinite(p.y)) return std::nullopt;
  return p;
}

}  // namespace

void GuidedMatchOptions::check() const {
  if (!(radius_px > 0)) throw std::invalid_argument("GuidedMatchOptions::radius_px must be positive");
  if (!(max_distance > 0)) throw std::invalid_argument("GuidedMatchOptions::max_distance must be positive");
}

bool plausibleView(const cv::Matx33d& H, int width, int height) {
  const double cx[4] = {-0.5, width - 0.5, width - 0.5, -0.5},
               cy[4] = {-0.5, -0.5, height - 0.5, height - 0.5};
  double x[4], y[4];
  for (int i = 0; i < 4; ++i) {
    const std::optional<cv::Point2d> p = project(H, cx[i], cy[i]);
    if (!p) return false;
    x[i] = p->x;
    y[i] = p->y;
  }
  // The reference's corners turn one way (cross products > 0 in image coordinates, y down);
  // a convex, unmirrored image turns the same way at every corner.
  for (int i = 0; i < 4; ++i) {
    const int j = (i + 1) % 4, k = (i + 2) % 4;
    const double cross = (x[j] - x[i]) * (y[k] - y[j]) - (y[j] - y[i]) * (x[k] - x[j]);
    if (!(cross > 0)) return false;
  }
  return true;
}

int inlierCells(const std::vector<cv::DMatch>& matches, const std::vector<uchar>& mask,
                std::span<const Keypoint> reference, int width, int height) {
  if (mask.size() != matches.size()) throw std::invalid_argument("inlierCells: one mask entry per match");
  if (width <= 0 || height <= 0) throw std::invalid_argument("inlierCells: the reference needs a size");
  unsigned cells = 0;
  for (size_t i = 0; i < matches.size(); ++i) {
    if (!mask[i]) continue;
    const size_t j = size_t(matches[i].trainIdx);
    if (j >= reference.size())
      throw std::invalid_argument("inlierCells: trainIdx past the reference's keypoints");
    // Pixel centres at integers: the reference spans -0.5 .. width - 0.5.
    const int cx = std::clamp(int(4 * (reference[j].x + 0.5f) / float(width)), 0, 3);
    const int cy = std::clamp(int(4 * (reference[j].y + 0.5f) / float(height)), 0, 3);
    cells |= 1u << (cy * 4 + cx);
  }
  return std::popcount(cells);
}

std::vector<uchar> reprojectionInliers(const cv::Matx33d& H, const std::vector<cv::DMatch>& matches,
                                       std::span<const Keypoint> reference, std::span<const Keypoint> frame,
                                       double max_px) {
  std::vector<uchar> mask(matches.size(), 0);
  for (size_t i = 0; i < matches.size(); ++i) {
    const size_t j = size_t(matches[i].trainIdx), q = size_t(matches[i].queryIdx);
    if (j >= reference.size() || q >= frame.size())
      throw std::invalid_argument("reprojectionInliers: a match past the keypoints");
    const std::optional<cv::Point2d> p = project(H, reference[j].x, reference[j].y);
    if (!p) continue;
    const double dx = p->x - frame[q].x, dy = p->y - frame[q].y;
    mask[i] = dx * dx + dy * dy <= max_px * max_px;
  }
  return mask;
}

std::vector<cv::DMatch> guidedMatches(std::span<const Keypoint> frame, const cv::Mat& frame_descriptors,
                                      std::span<const Keypoint> reference,
                                      const cv::Mat& reference_descriptors, const cv::Matx33d& H,
                                      const GuidedMatchOptions& opt) {
  opt.check();
  if (size_t(frame_descriptors.rows) != frame.size() ||
      size_t(reference_descriptors.rows) != reference.size())
    throw std::invalid_argument("guidedMatches: one descriptor row per keypoint");
  std::vector<cv::DMatch> out;
  if (frame.empty() || reference.empty()) return out;
  const cv::Mat fd = descriptorsAsBytes(frame_descriptors, "guidedMatches: frame"),
                rd = descriptorsAsBytes(reference_descriptors, "guidedMatches: reference");

  // The frame's keypoints in a grid of radius-sized cells: a projection's neighbours lie in
  // the 3 x 3 cells around it.
  float max_x = 0, max_y = 0;
  for (const Keypoint& k : frame) {
    max_x = std::max(max_x, k.x);
    max_y = std::max(max_y, k.y);
  }
  const float cell = opt.radius_px;
  const int gw = int(max_x / cell) + 1, gh = int(max_y / cell) + 1;
  std::vector<int> start(size_t(gw) * gh + 1, 0), order(frame.size());
  const auto cellOf = [&](const Keypoint& k) {
    return size_t(std::clamp(int(k.y / cell), 0, gh - 1)) * gw +
           size_t(std::clamp(int(k.x / cell), 0, gw - 1));
  };
  for (const Keypoint& k : frame) ++start[cellOf(k) + 1];
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < frame.size(); ++i) order[size_t(fill[cellOf(frame[i])]++)] = int(i);
  }

  struct Pair {
    int squared, frame, reference;
  };
  std::vector<Pair> pairs;
  const int max_squared = int(std::floor(double(opt.max_distance) * opt.max_distance));
  const float r2 = opt.radius_px * opt.radius_px;
  for (size_t j = 0; j < reference.size(); ++j) {
    const std::optional<cv::Point2d> p = project(H, reference[j].x, reference[j].y);
    if (!p) continue;  // behind the camera, or degenerate
    const float px = float(p->x), py = float(p->y);
    if (!(px > -cell && py > -cell && px < max_x + cell && py < max_y + cell)) continue;
    const int cx = int(std::floor(px / cell)), cy = int(std::floor(py / cell));
    for (int gy = std::max(cy - 1, 0); gy <= std::min(cy + 1, gh - 1); ++gy)
      for (int gx = std::max(cx - 1, 0); gx <= std::min(cx + 1, gw - 1); ++gx) {
        const size_t c = size_t(gy) * gw + size_t(gx);
        for (int s = start[c]; s < start[c + 1]; ++s) {
          const int i = order[size_t(s)];
          const float dx = frame[size_t(i)].x - px, dy = frame[size_t(i)].y - py;
          if (dx * dx + dy * dy > r2) continue;
          const int d2 = squaredDistanceBytes(fd.ptr<uint8_t>(i), rd.ptr<uint8_t>(int(j)));
          if (d2 <= max_squared) pairs.push_back({d2, i, int(j)});
        }
      }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) {
    return a.squared != b.squared ? a.squared < b.squared
                                  : (a.frame != b.frame ? a.frame < b.frame : a.reference < b.reference);
  });
  std::vector<char> frame_used(frame.size(), 0), reference_used(reference.size(), 0);
  for (const Pair& p : pairs) {
    if (frame_used[size_t(p.frame)] || reference_used[size_t(p.reference)]) continue;
    frame_used[size_t(p.frame)] = reference_used[size_t(p.reference)] = 1;
    out.emplace_back(p.frame, p.reference, std::sqrt(float(p.squared)));
  }
  std::sort(out.begin(), out.end(),
            [](const cv::DMatch& a, const cv::DMatch& b) { return a.queryIdx < b.queryIdx; });
  return out;
}

}  // namespace jaguar
