#include "recognition/rating.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <stdexcept>

#include "pipeline/image_geometry.hpp"
#include "recognition/recognizer.hpp"

namespace jaguar {

namespace {

// One view: the reference at `area` of the frame, tilted and rotated, then photographed.
cv::Mat renderView(const cv::Mat& reference, const RatingOptions& o, double area, std::mt19937_64& rng,
                   cv::RNG& noise_rng, cv::Matx33d& H) {
  std::uniform_real_distribution<double> u(-1, 1);
  const double s = std::sqrt(area * o.frame.area() / double(reference.cols * reference.rows));
  const double w = reference.cols * s, h = reference.rows * s, angle = u(rng) * 15 * std::numbers::pi / 180;
  std::array<cv::Point2d, 4> jitter;  // a tilt: each corner up to 8% of the size
  for (cv::Point2d& j : jitter) j = {u(rng) * 0.08 * w, u(rng) * 0.08 * h};
  const auto src = pixelCorners(reference.size());
  const auto dst = placedCorners({o.frame.width / 2.0, o.frame.height / 2.0}, {w, h}, angle, jitter);
  H = cv::Matx33d(cv::getPerspectiveTransform(src.data(), dst.data()));
  cv::Mat view(o.frame, reference.type(), cv::Scalar::all(128));
  cv::warpPerspective(reference, view, cv::Mat(H), o.frame, cv::INTER_AREA, cv::BORDER_TRANSPARENT);
  // The camera: exposure, defocus, sensor noise, JPEG.
  view.convertTo(view, -1, 0.95 + 0.2 * u(rng), 10 * u(rng));
  cv::GaussianBlur(view, view, cv::Size(0, 0), 0.6 + 0.3 * u(rng));
  cv::Mat noise(view.size(), CV_16SC(view.channels()));
  noise_rng.fill(noise, cv::RNG::NORMAL, 0, 2);
  cv::add(view, noise, view, cv::noArray(), view.depth());  // saturated to 0..255
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", view, jpeg, {cv::IMWRITE_JPEG_QUALITY, 85});
  return cv::imdecode(jpeg, cv::IMREAD_UNCHANGED);
}

}  // namespace

Rating rateReference(const cv::Mat& image, FeatureExtractor& extractor, const RatingOptions& o) {
  if (image.empty()) throw std::invalid_argument("rateReference: an empty image");
  Rating r;
  const Features ref = extractor.extract(image);
  r.features = int(ref.size());
  cv::Mat ref_desc;
  ref.descriptors.convertTo(ref_desc, CV_32F);
  std::mt19937_64 rng(o.seed);
  cv::RNG noise_rng(o.seed);  // the sensor noise's, not the thread's shared cv::theRNG()
  const cv::BFMatcher matcher(cv::NORM_L2);
  double sum = 0;
  int views = 0;
  for (double area : o.areas)
    for (int v = 0; v < o.views_per_area; ++v, ++views) {
      cv::Matx33d H;
      const cv::Mat view = renderView(image, o, area, rng, noise_rng, H);
      int correct = 0;
      if (r.features >= 2) {
        const Features f = extractor.extract(view);
        cv::Mat desc;
        f.descriptors.convertTo(desc, CV_32F);
        std::vector<std::vector<cv::DMatch>> knn;
        if (f.size() > 0) matcher.knnMatch(desc, ref_desc, knn, 2);
        for (const auto& m : knn) {
          if (m.size() < 2 || m[0].distance >= 0.8f * m[1].distance) continue;
          const Keypoint& a = ref.keypoints[size_t(m[0].trainIdx)];
          const Keypoint& b = f.keypoints[size_t(m[0].queryIdx)];
          const cv::Vec3d p = H * cv::Vec3d(a.x, a.y, 1);
          correct += std::hypot(p[0] / p[2] - b.x, p[1] / p[2] - b.y) <= 3.0;
        }
      }
      r.correct.push_back(correct);
      sum += std::min(1.0, correct / (2.0 * std::max(1, o.min_inliers)));
    }
  r.score = views ? int(std::lround(100 * sum / views)) : 0;
  return r;
}

std::vector<SimilarReference> similarReferences(Recognizer& recognizer, const cv::Mat& image,
                                                const std::string& self_id) {
  RecognizeOptions o = RecognizeOptions{}.withoutRetries();
  o.verify.enough_inliers = 0;  // every candidate verified, not only until one is sure
  const Recognition r = recognizer.recognize(image, o);
  std::vector<SimilarReference> out;
  for (const Recognition::Candidate& c : r.candidates)
    if (c.id != self_id && c.inliers >= o.verify.min_inliers)
      out.push_back({c.id, c.inliers, double(c.inliers) / std::max(1, r.features)});
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.inliers > b.inliers; });
  return out;
}

}  // namespace jaguar
