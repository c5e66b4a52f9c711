// jaguar-demo: runs the first pipeline stage (the Gaussian blur of the SIFT pyramid) on a
// generated camera frame, on the Vulkan device and on the CPU, and compares them: a quick check
// that a device works and computes what the CPU does.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/allocator.hpp"
#include "pipeline/gaussian_blur.hpp"
#include "runtime/context.hpp"
#include "tools/common/tool_common.hpp"
#include "tools/synth/synthetic_image.hpp"

using namespace jaguar;

namespace {}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();  // pipeline/allocator.hpp: SIFT's buffers are reused, not faulted in again
  CLI::App app{
      "jaguar-demo: generates a textured cover and a photo-like warped view of it, blurs the view with the "
      "Gaussian kernel of the first SIFT octave on the Vulkan device and on the CPU (OpenCV), and prints "
      "both "
      "times and their difference.\nDevice: JAGUAR_VK_DEVICE; validation: JAGUAR_VK_VALIDATION=1."};
  app.set_version_flag("--version", "jaguar-demo " JAGUAR_VERSION);
  int width = 640, height = 480, repeats = 10;
  uint64_t seed = 1;
  double sigma = 1.6;
  std::string out_dir, backend = "both";
  if (const char* env = std::getenv("JAGUAR_BACKEND")) backend = env;  // the variable every program honours
  app.add_option("--width", width, "frame width in pixels")
      ->capture_default_str()
      ->check(CLI::Range(16, 4096));
  app.add_option("--height", height, "frame height in pixels")
      ->capture_default_str()
      ->check(CLI::Range(16, 4096));
  app.add_option("--seed", seed, "seed of the generated images")->capture_default_str();
  app.add_option("--sigma", sigma, "Gaussian sigma (SIFT's first octave: 1.6)")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 32.0));
  app.add_option("--repeats", repeats, "timed runs per backend; medians are printed")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  app.add_option("--backend", backend, "vulkan, cpu or both (default: JAGUAR_BACKEND, else both)")
      ->capture_default_str()
      ->check(CLI::IsMember({"vulkan", "cpu", "both"}));
  app.add_option("--out", out_dir, "write reference.png, frame.png and blurred-<backend>.png to this folder");
  CLI11_PARSE(app, argc, argv);

  return tools::runMain("jaguar-demo", [&] {
    synth::TextureOptions texture;
    texture.seed = seed;
    synth::WarpOptions warp;
    warp.seed = seed;
    warp.out_width = width;
    warp.out_height = height;
    warp.min_scale = 0.8;
    warp.max_scale = 1.2;
    synth::Degradation degradation;
    degradation.blur_sigma = 0.8;
    degradation.noise_sigma = 2.0;
    degradation.jpeg_quality = 80;
    degradation.seed = seed;
    synth::WarpedPair pair = synth::makeWarpedPair(texture, warp, degradation);
    cv::Mat frame;
    synth::toGray(pair.query).convertTo(frame, CV_32F);
    std::printf("frame: %dx%d generated cover (seed %llu) under a random homography, sigma %.2f, radius %d\n",
                width, height, static_cast<unsigned long long>(seed), sigma, gaussianRadius(sigma));

    std::unique_ptr<Context> context;  // declared first: outlives the buffers made on it
    std::vector<std::unique_ptr<GaussianBlur>> blurs;
    if (backend != "cpu") {
      context = std::make_unique<Context>();
      std::printf("device: %s\n", tools::describe(context->device()).c_str());
      blurs.push_back(std::make_unique<VulkanGaussianBlur>(*context));
    }
    if (backend != "vulkan") blurs.push_back(std::make_unique<CpuGaussianBlur>());

    std::vector<std::vector<std::string>> table = {{"backend", "stage", "median ms", "how"}};
    std::vector<cv::Mat> results;
    for (auto& b : blurs) {
      std::vector<std::vector<double>> stage_ms;
      std::vector<std::string> labels;
      cv::Mat result = b->blur(frame, sigma);  // warm-up: pipelines, buffers
      for (int r = 0; r < repeats; ++r) {
        result = b->blur(frame, sigma);
        const auto& times = b->lastTimes();
        stage_ms.resize(times.size());
        labels.resize(times.size());
        for (size_t i = 0; i < times.size(); ++i) {
          stage_ms[i].push_back(times[i].ms);
          labels[i] = times[i].label;
        }
      }
      const bool device = dynamic_cast<VulkanGaussianBlur*>(b.get()) != nullptr;
      for (size_t i = 0; i < labels.size(); ++i)
        table.push_back({b->name(), labels[i], tools::fixed(tools::median(stage_ms[i]), 3),
                         device ? "device timestamps" : "host clock"});
      results.push_back(result);
      if (!out_dir.empty()) {
        std::filesystem::create_directories(out_dir);
        cv::Mat u8;
        result.convertTo(u8, CV_8U);
        cv::imwrite(out_dir + "/blurred-" + std::string(device ? "vulkan" : "cpu") + ".png", u8);
      }
    }
    std::printf("\n");
    tools::printTable(table);
    if (results.size() == 2) {
      const double max_diff = cv::norm(results[0], results[1], cv::NORM_INF);
      const double rel = cv::norm(results[0], results[1], cv::NORM_L2) / cv::norm(results[1], cv::NORM_L2);
      std::printf("\nvulkan vs cpu: max |difference| %.2e grey levels, relative L2 error %.2e\n", max_diff,
                  rel);
      if (rel > 1e-5) throw std::runtime_error("the Vulkan and CPU blurs disagree");
    }
    if (context) tools::requireCleanValidation(*context);
    if (!out_dir.empty()) {
      cv::imwrite(out_dir + "/reference.png", pair.reference);
      cv::imwrite(out_dir + "/frame.png", pair.query);
      std::printf("images written to %s\n", out_dir.c_str());
    }
    return 0;
  });
}
