// jaguar-bench: benchmarks of the pipeline stages, Vulkan against the OpenCV baseline, one
// subcommand per stage (STYLE.md: benchmarks are programs that print tables).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/allocator.hpp"
#include "pipeline/features.hpp"
#include "pipeline/matcher.hpp"
#include "pipeline/vulkan_sift.hpp"
#include "runtime/context.hpp"
#include "tools/bench_encode.hpp"
#include "tools/bench_load.hpp"
#include "tools/bench_scale.hpp"
#include "tools/bench_search.hpp"
#include "tools/bench_stream.hpp"
#include "tools/common/tool_common.hpp"
#include "tools/synth/synthetic_image.hpp"

using namespace jaguar;
using Clock = std::chrono::steady_clock;

namespace {

// --- match ----------------------------------------------------------------------------------

struct MatchArgs {
  int queries = 1000;
  int train = 1000;
  int repeats = 20;
  uint64_t seed = 1;
  float ratio = MatchOptions{}.ratio;
  std::string json;
  // 0 / -1: the device's default shape (MatcherShape::forDevice).
  uint32_t workgroup = 0, queries_per_invocation = 0;
  int tile_rows = -1;
};

CLI::App* addMatchCommand(CLI::App& app, MatchArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "match",
      "brute-force 2-NN descriptor matching with Lowe's ratio test: VulkanMatcher vs OpenCV BFMatcher");
  cmd->footer(
      "Descriptors are integer-valued like SIFT's: train rows uniform in 0..255; every other query is a "
      "random train row plus noise of +-12 (about that many pass the ratio test), the rest are unrelated. "
      "Times are host wall clock per match() call with uploads and readback, medians after one warm-up "
      "call; 'device ms' is the sum of the Vulkan device timestamps. Where the device's default kernel "
      "is the byte kernel, a second Vulkan row runs the float kernel (for descriptors that are not "
      "integers 0..255). Fails when a Vulkan result differs from OpenCV's.");
  cmd->add_option("--query-count", a.queries, "query descriptors")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000000));
  cmd->add_option("--train", a.train, "train descriptors")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000000));
  cmd->add_option("--repeats", a.repeats, "timed calls per implementation")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  cmd->add_option("--seed", a.seed, "seed of the generated descriptors")->capture_default_str();
  cmd->add_option("--ratio", a.ratio, "Lowe's ratio")->capture_default_str()->check(CLI::Range(0.01, 1.0));
  cmd->add_option(
      "--json", a.json,
      "also write the rows as JSON: [{impl, queries, train, ms_median, matches, ratio_vs_opencv}]");
  cmd->add_option("--workgroup", a.workgroup,
                  "Vulkan kernel: invocations per workgroup (default: per device)")
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--queries-per-invocation", a.queries_per_invocation,
                  "Vulkan kernel: query descriptors per invocation (default: per device)")
      ->check(CLI::Range(1, 16));
  cmd->add_option("--tile-rows", a.tile_rows,
                  "Vulkan kernel: train rows staged through shared memory, 0 = none (default: per device)")
      ->check(CLI::Range(0, 64));
  return cmd;
}

// Integer-valued descriptors: train uniform in 0..255; the first half of the queries are
// noisy copies of random train rows, the rest unrelated.
void makeDescriptors(const MatchArgs& a, cv::Mat& query, cv::Mat& train) {
  synth::Rng rng(a.seed);
  train.create(a.train, kDescriptorLength, CV_32F);
  query.create(a.queries, kDescriptorLength, CV_32F);
  for (int r = 0; r < train.rows; ++r)
    for (int c = 0; c < kDescriptorLength; ++c) train.at<float>(r, c) = float(rng.uniformInt(0, 255));
  for (int r = 0; r < query.rows; ++r) {
    const bool copy = r < query.rows / 2 && train.rows > 0;
    const int src = copy ? int(rng.uniformInt(0, train.rows - 1)) : 0;
    for (int c = 0; c < kDescriptorLength; ++c) {
      const int64_t v =
          copy ? int64_t(train.at<float>(src, c)) + rng.uniformInt(-12, 12) : rng.uniformInt(0, 255);
      query.at<float>(r, c) = float(std::clamp<int64_t>(v, 0, 255));
    }
  }
}

int runMatch(const MatchArgs& a) {
  cv::Mat query, train;
  makeDescriptors(a, query, train);
  const MatchOptions options{a.ratio};
  std::printf(
      "match: %d queries x %d train descriptors (integer-valued, seed %llu), ratio %.2f, %d repeats\n",
      a.queries, a.train, static_cast<unsigned long long>(a.seed), a.ratio, a.repeats);

  Context context;
  std::printf("device: %s\n", tools::describe(context.device()).c_str());
  MatcherShape shape = MatcherShape::forDevice(context.device());
  if (a.workgroup) shape.workgroup = a.workgroup;
  if (a.queries_per_invocation) shape.queries_per_invocation = a.queries_per_invocation;
  if (a.tile_rows >= 0) shape.tile_rows = static_cast<uint32_t>(a.tile_rows);
  std::printf("Vulkan kernel: workgroup %u, %u queries per invocation, %s\n", shape.workgroup,
              shape.queries_per_invocation,
              shape.tile_rows
                  ? ("train tiles of " + std::to_string(shape.tile_rows) + " rows in shared memory").c_str()
                  : "train rows read from the buffer");
  std::fflush(stdout);

  std::vector<std::unique_ptr<DescriptorMatcher>> matchers;
  const std::string device = context.device().name;
  std::vector<std::string> labels = {"opencv BFMatcher", "vulkan (" + device + ")"};
  matchers.push_back(std::make_unique<CpuMatcher>());  // first: the baseline of the ratios
  matchers.push_back(std::make_unique<VulkanMatcher>(context, shape));
  if (shape.byte_kernel) {
    MatcherShape float_shape = shape;
    float_shape.byte_kernel = false;
    matchers.push_back(std::make_unique<VulkanMatcher>(context, float_shape));
    labels.push_back("vulkan float kernel (" + device + ")");
  }

  struct Result {
    std::string impl;
    double ms = 0, device_ms = -1;
    std::vector<cv::DMatch> matches;
  };
  std::vector<Result> results;
  for (size_t k = 0; k < matchers.size(); ++k) {
    DescriptorMatcher* m = matchers[k].get();
    Result r{labels[k], 0, -1, m->match(query, train, options)};  // warm-up: pipelines, buffers
    std::vector<double> host_ms, device_ms;
    for (int i = 0; i < a.repeats; ++i) {
      const auto t0 = Clock::now();
      r.matches = m->match(query, train, options);
      host_ms.push_back(msSince(t0));
      double dev = 0;
      for (const StageTime& t : m->lastTimes()) dev += t.ms;
      device_ms.push_back(dev);
    }
    r.ms = tools::median(host_ms);
    if (k > 0 && !m->lastTimes().empty()) r.device_ms = tools::median(device_ms);
    results.push_back(std::move(r));
  }

  std::vector<std::vector<std::string>> table = {
      {"impl", "ms median", "device ms", "matches", "ratio vs OpenCV"}};
  nlohmann::json rows = nlohmann::json::array();
  const double base = results.front().ms;
  for (const Result& r : results) {
    const double ratio = base > 0 ? r.ms / base : 0;
    table.push_back({r.impl, tools::fixed(r.ms, 3), r.device_ms >= 0 ? tools::fixed(r.device_ms, 3) : "-",
                     std::to_string(r.matches.size()), tools::fixed(ratio, 2)});
    rows.push_back({{"impl", r.impl},
                    {"queries", a.queries},
                    {"train", a.train},
                    {"ms_median", r.ms},
                    {"matches", r.matches.size()},
                    {"ratio_vs_opencv", ratio}});
  }
  std::printf("\n");
  tools::printTable(table);
  std::printf("(ratio: time / OpenCV's time; device ms: sum of the Vulkan device timestamps)\n");

  // The Vulkan matches must be OpenCV's: same pairs, same distances (exact for integers).
  const auto& want = results.front().matches;
  for (size_t k = 1; k < results.size(); ++k) {
    const auto& got = results[k].matches;
    bool same = got.size() == want.size();
    for (size_t i = 0; same && i < want.size(); ++i)
      same = want[i].queryIdx == got[i].queryIdx && want[i].trainIdx == got[i].trainIdx &&
             std::abs(want[i].distance - got[i].distance) <= 1e-3f * std::max(1.0f, want[i].distance);
    if (!same) throw std::runtime_error(results[k].impl + ": the matches differ from OpenCV's");
  }
  std::printf("vulkan vs opencv: identical matches (%zu)\n", want.size());

  tools::requireCleanValidation(context);
  if (!a.json.empty()) {
    tools::writeJson(a.json, rows);
    std::printf("rows written to %s\n", a.json.c_str());
  }
  return 0;
}

// --- sift -----------------------------------------------------------------------------------

struct SiftArgs {
  std::vector<std::string> images;
  std::string resolutions = "400x533,800x1066,1536x1024";
  int repeats = 10;
  int max_features = SiftOptions{}.max_features;
  std::string json;
  bool per_dispatch = false;
};

CLI::App* addSiftCommand(CLI::App& app, SiftArgs& a) {
  CLI::App* cmd = app.add_subcommand("sift", "SIFT feature extraction: VulkanSift vs OpenCV's cv::SIFT");
  cmd->footer(
      "Without IMAGES, generated textured covers of each resolution are used. An image is resized so that "
      "its pixel count equals the resolution's, keeping its aspect ratio (../shared/data/README.md). Times "
      "are host wall clock per extract() call (upload, all kernels, readback): each image's median over the "
      "repeats after one warm-up call, averaged over the images, the two implementations taking turns; the "
      "Vulkan stage table gives device timestamps, averaged the same way.");
  cmd->add_option("images", a.images, "images to extract from (any format OpenCV reads)")
      ->check(CLI::ExistingFile);
  // One comma-separated string, split later: a vector option would swallow the image paths.
  cmd->add_option("--resolutions", a.resolutions, "WxH sizes to run at, comma-separated")
      ->capture_default_str();
  cmd->add_option("--repeats", a.repeats, "timed calls per image and implementation")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--max-features", a.max_features, "keypoints kept per image (0 = all)")
      ->capture_default_str()
      ->check(CLI::Range(0, 100000));
  cmd->add_option("--json", a.json,
                  "also write the rows as JSON: [{resolution, impl, ms_median, features, ratio_vs_opencv}]");
  cmd->add_flag("--per-dispatch", a.per_dispatch,
                "also time every Vulkan dispatch (a timestamp after each) and print them by kernel");
  return cmd;
}

cv::Size parseResolution(const std::string& text) {
  int w = 0, h = 0;
  char x = 0;
  std::istringstream in(text);
  if (!(in >> w >> x >> h) || x != 'x' || w < 16 || h < 16 || w > 4096 || h > 4096)
    throw std::runtime_error("resolution \"" + text + "\" is not WxH with sides in 16..4096");
  return {w, h};
}

// Same pixel count as `target`, same aspect ratio as the image.
cv::Mat resizeToPixelCount(const cv::Mat& image, cv::Size target) {
  const double scale = std::sqrt(double(target.area()) / image.total());
  cv::Mat out;
  cv::resize(image, out,
             cv::Size(std::max(16, int(std::lround(image.cols * scale))),
                      std::max(16, int(std::lround(image.rows * scale)))),
             0, 0, cv::INTER_AREA);
  return out;
}

int runSift(const SiftArgs& a) {
  std::vector<cv::Mat> sources;
  for (const auto& path : a.images) {
    cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (img.empty()) throw std::runtime_error("cannot decode " + path);
    sources.push_back(img);
  }
  Context context;
  std::printf("sift: %s, %d repeats, at most %d features\ndevice: %s\n",
              a.images.empty() ? "generated covers" : (std::to_string(a.images.size()) + " image(s)").c_str(),
              a.repeats, a.max_features, tools::describe(context.device()).c_str());
  std::fflush(stdout);
  SiftOptions options;
  options.max_features = a.max_features;
  OpenCvSift opencv(options);
  VulkanSift vulkan(context, options);
  vulkan.timeEachDispatch(a.per_dispatch);
  FeatureExtractor* impls[2] = {&opencv, &vulkan};

  std::vector<std::vector<std::string>> table = {
      {"resolution", "impl", "ms median", "features", "ratio vs OpenCV"}};
  std::vector<std::vector<std::string>> stages = {{"resolution", "stage", "device ms median"}};
  std::vector<std::vector<std::string>> kernels = {
      {"resolution", "kernel (constants)", "dispatches", "device ms median"}};
  nlohmann::json rows = nlohmann::json::array();
  std::vector<std::string> resolutions;
  std::istringstream list(a.resolutions);
  for (std::string r; std::getline(list, r, ',');)
    if (!r.empty()) resolutions.push_back(r);
  for (const std::string& res : resolutions) {
    const cv::Size size = parseResolution(res);
    std::vector<cv::Mat> images;
    if (sources.empty()) {
      for (uint64_t seed = 1; seed <= 3; ++seed) {
        synth::TextureOptions t;
        t.width = size.width;
        t.height = size.height;
        t.seed = seed;
        t.shapes = std::max(60, size.area() / 3000);  // texture density like a 375x500 cover
        images.push_back(synth::toGray(synth::makeTexturedImage(t)));
      }
    } else {
      for (const cv::Mat& s : sources) images.push_back(resizeToPixelCount(s, size));
    }
    // The implementations take turns on each image, so that both see the same machine: the
    // shared 2-core VMs drift by 2x within a minute, and the ratio is what is compared.
    // Each image's median, averaged over the images: a median over all images' runs together
    // falls between the images' clusters of times, and jumps with small changes in one of them.
    constexpr int kImpls = 2;
    double mean_ms[kImpls] = {};
    std::vector<double> features[kImpls];
    std::map<std::string, double> stage_ms;                      // mean of the images' medians
    std::map<std::string, std::pair<double, double>> kernel_ms;  // dispatches, ms: as stage_ms
    for (const cv::Mat& img : images) {
      for (FeatureExtractor* impl : impls) impl->extract(img);  // warm-up: pipelines, buffers
      std::vector<double> ms[kImpls];
      std::map<std::string, std::vector<double>> image_stage_ms;
      std::map<std::string, std::vector<double>> image_kernel_ms;  // per call: each kernel's sum
      std::map<std::string, double> image_kernel_count;
      for (int r = 0; r < a.repeats; ++r)
        for (int k = 0; k < kImpls; ++k) {
          const auto t0 = Clock::now();
          const Features f = impls[k]->extract(img);
          ms[k].push_back(msSince(t0));
          features[k].push_back(double(f.size()));
          if (impls[k] != &vulkan) continue;
          for (const StageTime& t : impls[k]->lastTimes()) image_stage_ms[t.label].push_back(t.ms);
          std::map<std::string, double> sums;
          for (const StageTime& t : vulkan.lastDispatchTimes()) sums[t.label] += t.ms;
          for (const auto& [label, sum] : sums) image_kernel_ms[label].push_back(sum);
          if (r == 0)
            for (const StageTime& t : vulkan.lastDispatchTimes()) image_kernel_count[t.label] += 1;
        }
      for (int k = 0; k < kImpls; ++k) mean_ms[k] += tools::median(ms[k]) / double(images.size());
      for (const auto& [label, times] : image_stage_ms)
        stage_ms[label] += tools::median(times) / double(images.size());
      for (const auto& [label, times] : image_kernel_ms) {
        kernel_ms[label].first += image_kernel_count[label] / double(images.size());
        kernel_ms[label].second += tools::median(times) / double(images.size());
      }
    }
    const double base_ms = mean_ms[0];
    for (int k = 0; k < kImpls; ++k) {
      const double ratio = base_ms > 0 ? mean_ms[k] / base_ms : 0;
      table.push_back({res, impls[k]->name(), tools::fixed(mean_ms[k], 1),
                       tools::fixed(tools::median(features[k]), 0), tools::fixed(ratio, 2)});
      rows.push_back({{"resolution", res},
                      {"impl", impls[k]->name()},
                      {"ms_median", mean_ms[k]},
                      {"features", tools::median(features[k])},
                      {"ratio_vs_opencv", ratio}});
    }
    for (const auto& label : {"pyramid", "detect", "refine", "orientation", "select", "descriptors"})
      if (stage_ms.count(label)) stages.push_back({res, label, tools::fixed(stage_ms[label], 2)});
    std::vector<std::pair<std::string, std::pair<double, double>>> by_time(kernel_ms.begin(),
                                                                           kernel_ms.end());
    std::sort(by_time.begin(), by_time.end(),
              [](const auto& x, const auto& y) { return x.second.second > y.second.second; });
    for (const auto& [label, v] : by_time)
      kernels.push_back({res, label, tools::fixed(v.first, 1), tools::fixed(v.second, 2)});
  }
  std::printf("\n");
  tools::printTable(table);
  std::printf("\nVulkan device time by stage:\n");
  tools::printTable(stages);
  if (a.per_dispatch) {
    std::printf("\nVulkan device time by kernel (--per-dispatch: a timestamp after every dispatch):\n");
    tools::printTable(kernels);
  }
  tools::requireCleanValidation(context);
  if (!a.json.empty()) {
    tools::writeJson(a.json, rows);
    std::printf("rows written to %s\n", a.json.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();  // pipeline/allocator.hpp: SIFT's buffers are reused, not faulted in again
  CLI::App app{
      "jaguar-bench: benchmarks of pipeline stages on the chosen Vulkan device against the OpenCV "
      "baseline; one subcommand per stage, each prints a table (and writes JSON with --json).\n"
      "Device: JAGUAR_VK_DEVICE (index or name); validation: JAGUAR_VK_VALIDATION=1."};
  app.set_version_flag("--version", "jaguar-bench " JAGUAR_VERSION);
  app.require_subcommand(1);
  MatchArgs match_args;
  CLI::App* match = addMatchCommand(app, match_args);
  SiftArgs sift_args;
  CLI::App* sift = addSiftCommand(app, sift_args);
  bench::EncodeArgs encode_args;
  CLI::App* encode = bench::addEncodeCommand(app, encode_args);
  bench::WordsArgs words_args;
  CLI::App* words = bench::addWordsCommand(app, words_args);
  bench::GmmArgs gmm_args;
  CLI::App* gmm = bench::addGmmCommand(app, gmm_args);
  bench::SearchArgs search_args;
  CLI::App* search = bench::addSearchCommand(app, search_args);
  bench::LoadArgs load_args;
  CLI::App* load = bench::addLoadCommand(app, load_args);
  bench::LatencyArgs latency_args;
  CLI::App* latency = bench::addLatencyCommand(app, latency_args);
  bench::ScalingArgs scaling_args;
  CLI::App* scaling = bench::addScalingCommand(app, scaling_args);
  bench::StreamArgs stream_args;
  CLI::App* stream = bench::addStreamCommand(app, stream_args);
  bench::ScaleArgs scale_args;
  CLI::App* scale = bench::addScaleCommand(app, scale_args);
  CLI11_PARSE(app, argc, argv);

  return tools::runMain("jaguar-bench", [&] {
    if (*match) return runMatch(match_args);
    if (*sift) return runSift(sift_args);
    if (*encode) return bench::runEncode(encode_args);
    if (*words) return bench::runWords(words_args);
    if (*gmm) return bench::runGmm(gmm_args);
    if (*search) return bench::runSearch(search_args);
    if (*load) return bench::runLoad(load_args);
    if (*latency) return bench::runLatency(latency_args);
    if (*scaling) return bench::runScaling(scaling_args);
    if (*stream) return bench::runStream(stream_args);
    if (*scale) return bench::runScale(scale_args);
    return 1;
  });
}
