// jaguar-demo-data: a small synthetic reference set and a photo-like query of one of them, for
// trying jaguar-index and jaguar-server without real photos.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "tools/common/tool_common.hpp"
#include "tools/synth/synthetic_image.hpp"

using namespace jaguar;

int main(int argc, char** argv) {
  CLI::App app{
      "jaguar-demo-data: writes OUT/covers/cover-NN.png (generated 375x500 covers) and OUT/query.jpg (a "
      "perspective photo of one of them, ~400x533 JPEG as the AR client sends)."};
  std::string out;
  int covers = 20, which = 7;
  uint64_t seed = 1;
  app.add_option("--out", out, "folder to write")->required();
  app.add_option("--covers", covers, "covers")->capture_default_str()->check(CLI::Range(1, 10000));
  app.add_option("--query-of", which, "cover the query shows")
      ->capture_default_str()
      ->check(CLI::Range(0, 9999));
  app.add_option("--seed", seed, "seed of the first cover")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  return tools::runMain("jaguar-demo-data", [&] {
    if (which >= covers) throw std::runtime_error("--query-of must be below --covers");
    namespace fs = std::filesystem;
    fs::create_directories(fs::path(out) / "covers");
    for (int i = 0; i < covers; ++i) {
      synth::TextureOptions t;
      t.seed = seed + uint64_t(i);
      t.shapes = 150;
      char name[32];
      std::snprintf(name, sizeof name, "cover-%02d.png", i);
      if (!cv::imwrite((fs::path(out) / "covers" / name).string(), synth::makeTexturedImage(t)))
        throw std::runtime_error("cannot write into " + out);
    }
    synth::TextureOptions t;
    t.seed = seed + uint64_t(which);
    t.shapes = 150;
    synth::WarpOptions warp;
    warp.min_scale = 0.8;
    warp.max_scale = 1.1;
    warp.out_width = 400;
    warp.out_height = 533;
    warp.seed = seed * 31 + 7;
    synth::Degradation d;
    d.noise_sigma = 2;
    d.jpeg_quality = 80;
    const synth::WarpedPair pair = synth::makeWarpedPair(t, warp, d);
    const std::string query = (fs::path(out) / "query.jpg").string();
    cv::imwrite(query, pair.query, {cv::IMWRITE_JPEG_QUALITY, 80});
    std::printf("%d covers in %s/covers; %s shows cover-%02d\n", covers, out.c_str(), query.c_str(), which);
    return 0;
  });
}
