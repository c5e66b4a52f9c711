// A small index of generated covers, as the recognition and server tests need one.
#pragma once

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "index_builder/builder.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar::test {

/// A generated cover's texture: distinct per seed, `shapes` dense enough for a few hundred
/// SIFT features at this size.
inline synth::TextureOptions coverTexture(uint64_t seed, int width = 240, int height = 320,
                                          int shapes = 120) {
  synth::TextureOptions t;
  t.width = width;
  t.height = height;
  t.seed = seed;
  t.shapes = shapes;
  return t;
}

/// Options for an index of a handful of covers: a small PCA and GMM, and short LSH hashes (with
/// few references, long hashes leave a photo's buckets empty).
inline IndexBuildOptions smallIndexOptions() {
  IndexBuildOptions options;
  options.backend = "cpu";
  options.training.pca_dims = 32;
  options.training.gmm.components = 8;
  options.lsh.tables = 16;
  options.lsh.bits = 2;
  options.tilt_views = 0;  // tests that need tilted views set them
  return options;
}

/// Writes images[i] as dir/cover<i>.png (id "cover<i>", name "Cover <i>"), builds their index
/// with the CPU backend, writes it to dir/index.jgi, opens it.
inline IndexFile writeIndexOf(const std::filesystem::path& dir, const std::vector<cv::Mat>& images) {
  std::filesystem::create_directories(dir);
  std::vector<ImageSource> sources;
  for (size_t i = 0; i < images.size(); ++i) {
    const std::string p = (dir / ("cover" + std::to_string(i) + ".png")).string();
    cv::imwrite(p, images[i]);
    sources.push_back({"cover" + std::to_string(i), "Cover " + std::to_string(i), p});
  }
  const IndexBuildOptions options = smallIndexOptions();
  IndexBackend backend("cpu", options.sift);
  const std::string index = (dir / "index.jgi").string();
  writeIndex(index, buildIndex(sources, options, backend, {}, [](const std::string&) {}));
  return IndexFile::open(index);
}

/// `photo` scaled to fit a frame of `size` (aspect kept) and centred on grey, as a phone of
/// another shape frames the same view; `to_frame` maps the photo's pixels to the frame's
/// (pixel centres at integers).
inline cv::Mat fitIntoFrame(const cv::Mat& photo, cv::Size size, cv::Matx33d& to_frame) {
  const double s = std::min(double(size.width) / photo.cols, double(size.height) / photo.rows);
  const int w = std::max(1, int(std::lround(photo.cols * s))),
            h = std::max(1, int(std::lround(photo.rows * s)));
  cv::Mat scaled, frame(size, photo.type(), cv::Scalar::all(128));
  cv::resize(photo, scaled, cv::Size(w, h), 0, 0, s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  const int ox = (size.width - w) / 2, oy = (size.height - h) / 2;
  scaled.copyTo(frame(cv::Rect(ox, oy, w, h)));
  const double sx = double(w) / photo.cols, sy = double(h) / photo.rows;
  to_frame = cv::Matx33d(sx, 0, 0.5 * sx - 0.5 + ox, 0, sy, 0.5 * sy - 0.5 + oy, 0, 0, 1);
  return frame;
}

/// writeIndexOf the covers cover(first_seed + i), i < count.
inline IndexFile writeGeneratedIndex(const std::filesystem::path& dir, int count, uint64_t first_seed,
                                     const std::function<synth::TextureOptions(uint64_t)>& cover) {
  std::vector<cv::Mat> images;
  for (int i = 0; i < count; ++i) images.push_back(synth::makeTexturedImage(cover(first_seed + uint64_t(i))));
  return writeIndexOf(dir, images);
}

}  // namespace jaguar::test
