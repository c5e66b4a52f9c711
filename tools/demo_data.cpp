// jaguar-demo-data: a small synthetic reference set and a photo-like query of one of them, for
// trying jaguar-index and jaguar-server without real photos.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "tools/common/tool_common.hpp"
#include "tools/synth/synthetic_image.hpp"

using namespace jaguar;

namespace {

synth::TextureOptions coverTexture(uint64_t seed) {
  synth::TextureOptions t;
  t.seed = seed;
  t.shapes = 150;
  return t;
}

// A perspective photo of a cover, ~400x533 JPEG as the AR client sends.
cv::Mat photoOf(uint64_t cover_seed, uint64_t warp_seed) {
  synth::WarpOptions warp;
  warp.min_scale = 0.8;
  warp.max_scale = 1.1;
  warp.out_width = 400;
  warp.out_height = 533;
  warp.seed = warp_seed;
  synth::Degradation d;
  d.noise_sigma = 2;
  d.jpeg_quality = 80;
  return synth::makeWarpedPair(coverTexture(cover_seed), warp, d).query;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "jaguar-demo-data: writes OUT/covers/cover-NN.png (generated 375x500 covers), OUT/query.jpg (a "
      "perspective photo of one of them, ~400x533 JPEG as the AR client sends), OUT/new-cover.png (a cover "
      "that is not among them, to add to a running server), and OUT/queries/*.jpg with OUT/queries.csv "
      "(columns query,reference; reference none for photos of the new cover)."};
  app.set_version_flag("--version", "jaguar-demo-data " JAGUAR_VERSION);
  std::string out;
  int covers = 20, which = 7, queries = 20;
  uint64_t seed = 1;
  app.add_option("--out", out, "folder to write")->required();
  app.add_option("--covers", covers, "covers")->capture_default_str()->check(CLI::Range(1, 10000));
  app.add_option("--query-of", which, "cover the query shows")
      ->capture_default_str()
      ->check(CLI::Range(0, 9999));
  app.add_option("--query-count", queries, "photos in OUT/queries (one in ten of the new cover)")
      ->capture_default_str()
      ->check(CLI::Range(0, 100000));
  app.add_option("--seed", seed, "seed of the first cover")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  return tools::runMain("jaguar-demo-data", [&] {
    if (which >= covers) throw std::runtime_error("--query-of must be below --covers");
    namespace fs = std::filesystem;
    fs::create_directories(fs::path(out) / "covers");
    fs::create_directories(fs::path(out) / "queries");
    auto write = [&](const fs::path& p, const cv::Mat& image) {
      if (!cv::imwrite(p.string(), image, {cv::IMWRITE_JPEG_QUALITY, 80}))
        throw std::runtime_error("cannot write " + p.string());
    };
    char name[64];
    for (int i = 0; i < covers; ++i) {
      std::snprintf(name, sizeof name, "cover-%02d.png", i);
      write(fs::path(out) / "covers" / name, synth::makeTexturedImage(coverTexture(seed + uint64_t(i))));
    }
    const uint64_t new_seed = seed + uint64_t(covers);  // the next seed: not among the covers
    write(fs::path(out) / "new-cover.png", synth::makeTexturedImage(coverTexture(new_seed)));
    write(fs::path(out) / "query.jpg", photoOf(seed + uint64_t(which), seed * 31 + 7));
    std::ofstream csv(fs::path(out) / "queries.csv");
    csv << "query,reference\n";
    for (int q = 0; q < queries; ++q) {
      const bool none = q % 10 == 9;
      const int cover = q % covers;
      std::snprintf(name, sizeof name, "queries/%04d.jpg", q);
      write(fs::path(out) / name,
            photoOf(none ? new_seed : seed + uint64_t(cover), seed * 1000 + uint64_t(q)));
      char reference[32];
      std::snprintf(reference, sizeof reference, "cover-%02d", cover);
      csv << name << "," << (none ? "none" : reference) << "\n";
    }
    if (!csv.flush()) throw std::runtime_error("cannot write " + out + "/queries.csv");
    std::printf("%d covers in %s/covers; %s/query.jpg shows cover-%02d; %d photos listed in %s/queries.csv\n",
                covers, out.c_str(), out.c_str(), which, queries, out.c_str());
    return 0;
  });
}
