// jaguar-synth: a reference set of any size with ground truth: N generated covers (an index's
// references) and query photos of some of them, with the true reference and corners (CSV).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <thread>

#include "index_builder/progress.hpp"
#include "pipeline/allocator.hpp"
#include "tools/common/tool_common.hpp"
#include "tools/synth/dataset.hpp"
#include "tools/synth/synthetic_image.hpp"

using namespace jaguar;
namespace fs = std::filesystem;

namespace {

// body(i) for i < n on `threads` threads, with a progress bar.
void parallelFor(size_t n, int threads, const std::string& what, const std::function<void(size_t)>& body) {
  ProgressBar bar(what, what);
  forEachWithProgress(n, threads, bar, [&](size_t i, int) { body(i); });
}

}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();  // pipeline/allocator.hpp: SIFT's buffers are reused, not faulted in again
  CLI::App app{
      "jaguar-synth: N generated 375x500 covers (crops of --sources photos, or procedural textures, with "
      "titles and authors in the system's DejaVu fonts) in OUT/covers with OUT/covers.csv (id,name,path: "
      "jaguar-index build --images OUT/covers.csv), and query photos of randomly chosen covers in "
      "OUT/queries with OUT/queries.csv (query,reference,x0,y0,x1,y1,x2,y2,x3,y3: the cover's corners "
      "in the photo; reference none for photos of covers not in the set). Deterministic from --seed."};
  app.set_version_flag("--version", "jaguar-synth " JAGUAR_VERSION);
  std::string out, sources;
  std::vector<std::string> clutter;
  size_t covers = 1000, queries = 200;
  double none_fraction = 0.1;
  uint64_t seed = 1;
  int threads = 0;
  bool no_fonts = false;
  synth::QueryOptions q;
  app.add_option("--out", out, "folder to write")->required();
  app.add_option("--covers", covers, "covers (references)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  app.add_option("--query-count", queries, "query photos")->capture_default_str();
  app.add_option("--none-fraction", none_fraction, "fraction of queries showing a cover not in the set")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--sources", sources, "folder of photos to crop from (e.g. ../shared/data/refs/imagenet)")
      ->check(CLI::ExistingDirectory);
  app.add_option(
         "--clutter", clutter,
         "folders of photos for the queries' backgrounds and for the covers of none queries (default: "
         "--sources). Photos that --sources also crops covers from put indexed content in the clutter "
         "and make none covers share crops with indexed ones: keep them apart for clean ground truth")
      ->check(CLI::ExistingDirectory);
  app.add_flag("--no-fonts", no_fonts, "OpenCV's Hershey fonts instead of the TrueType ones");
  app.add_option("--seed", seed, "seed of the whole set")->capture_default_str();
  app.add_option("--threads", threads, "threads (0: all cores)")->capture_default_str();
  app.add_option("--query-width", q.width, "stored query width (jaguar-eval resizes)")->capture_default_str();
  app.add_option("--query-height", q.height, "stored query height")->capture_default_str();
  app.add_option("--min-area", q.min_area, "least fraction of the frame the cover fills")
      ->capture_default_str();
  app.add_option("--max-area", q.max_area, "largest fraction of the frame the cover fills")
      ->capture_default_str();
  app.add_option("--max-tilt", q.max_tilt_deg, "largest out-of-plane angle (degrees)")->capture_default_str();
  app.add_option("--max-rotation", q.max_rotation_deg, "largest in-plane rotation (degrees)")
      ->capture_default_str();
  app.add_option("--glare", q.glare_probability, "probability of a glare spot")->capture_default_str();
  std::string preview;
  app.add_option("--preview", preview, "also write a PNG of the first covers and queries, side by side");
  CLI11_PARSE(app, argc, argv);
  return tools::runMain("jaguar-synth", [&] {
    q.check();
    const int n_threads = threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
    const std::vector<std::string> fonts =
        no_fonts ? std::vector<std::string>{} : synth::CoverMaterials::systemFonts();
    if (!no_fonts && fonts.empty())
      std::fprintf(stderr,
                   "jaguar-synth: no DejaVu fonts installed (fonts-dejavu-core); Hershey fonts instead\n");
    const synth::CoverMaterials materials(
        sources.empty() ? std::vector<std::string>{} : synth::CoverMaterials::listPhotos(sources), fonts);
    std::vector<std::string> clutter_photos;
    for (const std::string& c : clutter)
      for (std::string& p : synth::CoverMaterials::listPhotos(c)) clutter_photos.push_back(std::move(p));
    const synth::CoverMaterials clutter_materials(clutter_photos, fonts);
    const synth::CoverMaterials& scene = clutter.empty() ? materials : clutter_materials;
    std::fprintf(stderr,
                 "jaguar-synth: %zu covers, %zu queries; %zu source photos, %zu clutter photos, %zu fonts\n",
                 covers, queries, materials.photoCount(), scene.photoCount(), materials.fontCount());
    fs::create_directories(fs::path(out) / "covers");
    fs::create_directories(fs::path(out) / "queries");
    auto coverName = [](size_t i) {
      char s[32];
      std::snprintf(s, sizeof s, "synth-%06zu", i);
      return std::string(s);
    };
    parallelFor(covers, n_threads, "covers", [&](size_t i) {
      const std::string p = (fs::path(out) / "covers" / (coverName(i) + ".jpg")).string();
      if (!cv::imwrite(p, synth::makeCover(materials, seed, i), {cv::IMWRITE_JPEG_QUALITY, 95}))
        throw std::runtime_error("cannot write " + p);
    });
    {
      std::ofstream csv(fs::path(out) / "covers.csv");
      csv << "id,name,path\n";
      for (size_t i = 0; i < covers; ++i)
        csv << coverName(i) << "," << tools::csvField(synth::coverTitle(seed, i)) << ",covers/"
            << coverName(i) << ".jpg\n";
      if (!csv.flush()) throw std::runtime_error("cannot write " + out + "/covers.csv");
    }
    // Which cover each query shows: a seeded draw; "none" queries show covers past the set.
    synth::Rng pick(seed ^ 0x5eed);
    std::vector<int64_t> shows(queries);
    for (size_t j = 0; j < queries; ++j)
      shows[j] = pick.uniform01() < none_fraction ? -1 : pick.uniformInt(0, int64_t(covers) - 1);
    std::vector<std::string> lines(queries);
    parallelFor(queries, n_threads, "queries", [&](size_t j) {
      const bool none = shows[j] < 0;
      const uint64_t index = none ? uint64_t(covers) + j : uint64_t(shows[j]);
      const synth::SyntheticQuery sq = synth::makeQuery(
          synth::makeCover(none ? scene : materials, seed, index), scene, seed * 1000003 + j, q);
      char name[48];
      std::snprintf(name, sizeof name, "queries/%06zu.jpg", j);
      const std::string p = (fs::path(out) / name).string();
      if (!cv::imwrite(p, sq.image, {cv::IMWRITE_JPEG_QUALITY, 95}))
        throw std::runtime_error("cannot write " + p);
      std::string line = std::string(name) + "," + (none ? "none" : coverName(index));
      for (const cv::Point2d& c : sq.corners) line += "," + tools::fixed(c.x, 2) + "," + tools::fixed(c.y, 2);
      lines[j] = line;
    });
    std::ofstream csv(fs::path(out) / "queries.csv");
    csv << "query,reference,x0,y0,x1,y1,x2,y2,x3,y3\n";
    for (const std::string& l : lines) csv << l << "\n";
    if (!csv.flush()) throw std::runtime_error("cannot write " + out + "/queries.csv");
    if (!preview.empty()) {
      // Two rows: up to 6 covers, then up to 6 queries with their true corners outlined.
      const cv::Size cell(200, 267);
      cv::Mat sheet(2 * cell.height, 6 * cell.width, CV_8UC3, cv::Scalar(40, 40, 40));
      for (size_t i = 0; i < std::min<size_t>(6, covers); ++i) {
        cv::Mat c = cv::imread((fs::path(out) / "covers" / (coverName(i) + ".jpg")).string()), r;
        cv::resize(c, r, cell, 0, 0, cv::INTER_AREA);
        r.copyTo(sheet(cv::Rect(int(i) * cell.width, 0, cell.width, cell.height)));
      }
      for (size_t j = 0; j < std::min<size_t>(6, queries); ++j) {
        char name[48];
        std::snprintf(name, sizeof name, "queries/%06zu.jpg", j);
        cv::Mat c = cv::imread((fs::path(out) / name).string()), r;
        const double sx = double(cell.width) / c.cols, sy = double(cell.height) / c.rows;
        cv::resize(c, r, cell, 0, 0, cv::INTER_AREA);
        std::vector<cv::Point> quad;
        std::stringstream fields(lines[j]);
        std::string f;
        std::vector<double> v;
        for (int k = 0; std::getline(fields, f, ','); ++k)
          if (k >= 2) v.push_back(std::stod(f));
        for (size_t k = 0; k + 1 < v.size(); k += 2) quad.emplace_back(int(v[k] * sx), int(v[k + 1] * sy));
        if (shows[j] >= 0) cv::polylines(r, quad, true, cv::Scalar(0, 255, 0), 1, cv::LINE_AA);
        r.copyTo(sheet(cv::Rect(int(j) * cell.width, cell.height, cell.width, cell.height)));
      }
      if (!cv::imwrite(preview, sheet)) throw std::runtime_error("cannot write " + preview);
    }
    std::printf("wrote %zu covers (%s/covers.csv) and %zu queries (%s/queries.csv)\n", covers, out.c_str(),
                queries, out.c_str());
    return 0;
  });
}
