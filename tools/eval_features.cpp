// jaguar-eval-features: repeatability and matching score of VulkanSift and OpenCV's SIFT,
// side by side, on image pairs with a known homography (../shared/data/homography:
// HPatches graffiti 1 -> 2..6 and Mikolajczyk's graf1 -> graf3).
#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "pipeline/allocator.hpp"
#include "pipeline/features.hpp"
#include "pipeline/vulkan_sift.hpp"
#include "runtime/context.hpp"
#include "tools/common/tool_common.hpp"

using namespace jaguar;
namespace fs = std::filesystem;

namespace {

struct Pair {
  std::string name;
  std::string first, second;
  cv::Matx33d H;  // first -> second
};

cv::Matx33d readTextHomography(const fs::path& file) {
  std::ifstream in(file);
  cv::Matx33d H;
  for (int i = 0; i < 9; ++i)
    if (!(in >> H.val[i])) throw std::runtime_error("cannot read a 3x3 homography from " + file.string());
  return H;
}

std::vector<Pair> findPairs(const fs::path& root) {
  std::vector<Pair> pairs;
  const fs::path graffiti = root / "v_graffiti";
  for (int k = 2; k <= 6; ++k) {
    const fs::path h = graffiti / ("H_1_" + std::to_string(k));
    if (!fs::exists(h)) continue;
    pairs.push_back({"graffiti 1->" + std::to_string(k), (graffiti / "1.ppm").string(),
                     (graffiti / (std::to_string(k) + ".ppm")).string(), readTextHomography(h)});
  }
  const fs::path graf = root / "graf";
  if (fs::exists(graf / "H1to3p.xml")) {
    cv::FileStorage fsx((graf / "H1to3p.xml").string(), cv::FileStorage::READ);
    cv::Mat H;
    fsx["H13"] >> H;
    if (H.rows == 3 && H.cols == 3)
      pairs.push_back(
          {"graf 1->3", (graf / "graf1.png").string(), (graf / "graf3.png").string(), cv::Matx33d(H)});
  }
  if (pairs.empty())
    throw std::runtime_error("no image pairs with homographies under " + root.string() +
                             " (expected v_graffiti/H_1_k and graf/H1to3p.xml)");
  return pairs;
}

cv::Point2d apply(const cv::Matx33d& H, double x, double y) {
  const cv::Vec3d p = H * cv::Vec3d(x, y, 1);
  return {p[0] / p[2], p[1] / p[2]};
}

struct Scores {
  size_t keypoints1 = 0, keypoints2 = 0, visible = 0, repeated = 0, matches = 0, correct = 0;
  double corner_error = INFINITY;
  double ms = 0;
};

Scores evaluate(FeatureExtractor& sift, const cv::Mat& a, const cv::Mat& b, const cv::Matx33d& H) {
  Scores s;
  sift.extract(a);  // warm-up (pipelines, buffers)
  const auto t0 = std::chrono::steady_clock::now();
  Features fa = sift.extract(a), fb = sift.extract(b);
  s.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / 2;
  s.keypoints1 = fa.size();
  s.keypoints2 = fb.size();
  std::vector<char> visible(fa.size(), 0);
  for (size_t i = 0; i < fa.size(); ++i) {
    const cv::Point2d p = apply(H, fa.keypoints[i].x, fa.keypoints[i].y);
    if (p.x < 0 || p.y < 0 || p.x >= b.cols || p.y >= b.rows) continue;
    visible[i] = 1;
    ++s.visible;
    for (const Keypoint& q : fb.keypoints)
      if (std::hypot(q.x - p.x, q.y - p.y) <= 2.0) {
        ++s.repeated;
        break;
      }
  }
  if (fa.size() >= 2 && fb.size() >= 2) {
    cv::BFMatcher matcher(cv::NORM_L2);
    std::vector<std::vector<cv::DMatch>> knn;
    matcher.knnMatch(fa.descriptors, fb.descriptors, knn, 2);
    std::vector<cv::Point2f> src, dst;
    for (const auto& m : knn) {
      if (m.size() < 2 || !(m[0].distance < 0.8f * m[1].distance)) continue;
      const Keypoint &ka = fa.keypoints[m[0].queryIdx], &kb = fb.keypoints[m[0].trainIdx];
      ++s.matches;
      if (visible[m[0].queryIdx] && cv::norm(apply(H, ka.x, ka.y) - cv::Point2d(kb.x, kb.y)) <= 3.0)
        ++s.correct;
      src.emplace_back(ka.x, ka.y);
      dst.emplace_back(kb.x, kb.y);
    }
    if (src.size() >= 4) {
      cv::Mat F = cv::findHomography(src, dst, cv::USAC_MAGSAC, 3.0);
      if (!F.empty()) {
        s.corner_error = 0;
        const cv::Matx33d Fd(F);
        for (cv::Point2d c : {cv::Point2d(0, 0), cv::Point2d(a.cols - 1, 0),
                              cv::Point2d(a.cols - 1, a.rows - 1), cv::Point2d(0, a.rows - 1)})
          s.corner_error = std::max(s.corner_error, cv::norm(apply(Fd, c.x, c.y) - apply(H, c.x, c.y)));
      }
    }
  }
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();  // pipeline/allocator.hpp: SIFT's buffers are reused, not faulted in again
  CLI::App app{
      "jaguar-eval-features: repeatability (keypoints re-detected within 2 px under the true homography) and "
      "matching score (correct ratio-test matches within 3 px, per visible keypoint) of VulkanSift and "
      "OpenCV's "
      "SIFT, side by side, on image pairs with known homographies."};
  app.set_version_flag("--version", "jaguar-eval-features " JAGUAR_VERSION);
  std::string data = "../shared/data/homography", json, backend = "both";
  app.add_option("--data", data, "folder with v_graffiti/ (HPatches) and graf/ (Mikolajczyk)")
      ->capture_default_str();
  app.add_option("--backend", backend, "vulkan, cpu or both")
      ->capture_default_str()
      ->check(CLI::IsMember({"vulkan", "cpu", "both"}));
  app.add_option("--json", json, "also write the rows as JSON to this file");
  CLI11_PARSE(app, argc, argv);

  return tools::runMain("jaguar-eval-features", [&] {
    if (!fs::is_directory(data))
      throw std::runtime_error("no folder " + data + " (give the homography data with --data)");
    const auto pairs = findPairs(data);
    std::unique_ptr<Context> context;
    std::vector<std::unique_ptr<FeatureExtractor>> impls;
    if (backend != "vulkan") impls.push_back(std::make_unique<OpenCvSift>());
    if (backend != "cpu") {
      context = std::make_unique<Context>();
      std::printf("device: %s\n", tools::describe(context->device()).c_str());
      impls.push_back(std::make_unique<VulkanSift>(*context));
    }
    std::vector<std::vector<std::string>> table = {{"pair", "impl", "keypoints", "repeatability", "matches",
                                                    "matching score", "corner err px", "ms/image"}};
    nlohmann::json rows = nlohmann::json::array();
    for (const Pair& p : pairs) {
      const cv::Mat a = cv::imread(p.first, cv::IMREAD_GRAYSCALE),
                    b = cv::imread(p.second, cv::IMREAD_GRAYSCALE);
      if (a.empty() || b.empty()) throw std::runtime_error("cannot read " + (a.empty() ? p.first : p.second));
      for (auto& impl : impls) {
        const Scores s = evaluate(*impl, a, b, p.H);
        const double rep = s.visible ? double(s.repeated) / s.visible : 0;
        const double score = s.visible ? double(s.correct) / s.visible : 0;
        table.push_back({p.name, impl->name(),
                         std::to_string(s.keypoints1) + "/" + std::to_string(s.keypoints2),
                         tools::fixed(rep, 3), std::to_string(s.matches), tools::fixed(score, 3),
                         std::isfinite(s.corner_error) ? tools::fixed(s.corner_error, 2) : "none",
                         tools::fixed(s.ms, 1)});
        rows.push_back({{"pair", p.name},
                        {"impl", impl->name()},
                        {"keypoints", {s.keypoints1, s.keypoints2}},
                        {"repeatability", rep},
                        {"matches", s.matches},
                        {"matching_score", score},
                        {"corner_error_px", std::isfinite(s.corner_error) ? s.corner_error : -1.0},
                        {"ms_per_image", s.ms}});
      }
    }
    std::printf("\n");
    tools::printTable(table);
    if (context) tools::requireCleanValidation(*context);
    if (!json.empty()) {
      tools::writeJson(json,
                       {{"device", context ? context->device().name : std::string("cpu")}, {"rows", rows}});
    }
    return 0;
  });
}
