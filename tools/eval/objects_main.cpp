// jaguar-eval-objects: recall and precision per object of multi-object recognition
// (RecognizeOptions::objects = all) on frames composed from reference images: two to six
// references per frame, half of the frames with neighbours overlapping, on a background photo.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "host/recognize_options.hpp"
#include "index_builder/builder.hpp"
#include "index_builder/index_file.hpp"
#include "index_builder/progress.hpp"
#include "pipeline/allocator.hpp"
#include "pipeline/image_geometry.hpp"
#include "recognition/recognizer.hpp"
#include "runtime/context.hpp"
#include "tools/common/labelled_queries.hpp"
#include "tools/common/tool_common.hpp"
#include "tools/synth/synthetic_image.hpp"

using namespace jaguar;

namespace {

// Counts of one group of frames.
struct Tally {
  int frames = 0, objects = 0, reported = 0, correct = 0, frames_complete = 0;
  double ms = 0;
  double recall() const { return objects ? double(correct) / objects : 0; }
  double precision() const { return reported ? double(correct) / reported : 1; }
};

// A frame's truth: each reference's id and its outline in the frame.
struct Placed {
  std::string id;
  std::vector<cv::Point2f> outline;
};

// Which reports are right: a report is when it has the id of an object of the frame not found
// by an earlier report and a centre inside that object's outline; every other report is wrong.
std::vector<bool> judge(const std::vector<Placed>& truth, const std::vector<Recognition::Match>& reported) {
  std::vector<bool> found(truth.size(), false), right;
  for (const Recognition::Match& m : reported) {
    const cv::Point2f centre = (m.corners[0] + m.corners[1] + m.corners[2] + m.corners[3]) * 0.25f;
    bool ok = false;
    for (size_t t = 0; t < truth.size() && !ok; ++t)
      if (!found[t] && truth[t].id == m.id && cv::pointPolygonTest(truth[t].outline, centre, false) >= 0)
        found[t] = ok = true;
    right.push_back(ok);
  }
  return right;
}

}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();
  CLI::App app{
      "jaguar-eval-objects: recall and precision per object of recognising every object in a frame (the "
      "server's ?objects=all) on frames composed from an index's reference images: --min-objects to "
      "--max-objects references per frame, each tilted and rotated in its own cell of the frame, every "
      "second "
      "frame with neighbours overlapping, on a background photo, in frames of --resolution, with a camera's "
      "exposure, defocus, noise and JPEG"};
  app.set_version_flag("--version", "jaguar-eval-objects " JAGUAR_VERSION);
  std::string index_path, backend = "cpu", resolution = "400x533", json_path;
  std::vector<std::string> references, backgrounds;
  int frames = 100, min_objects = 2, max_objects = 6;
  uint64_t seed = 1;
  bool allow_other = false;
  app.add_option("--index", index_path, "index file (jaguar-index build)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option(
         "--references", references,
         "the index's reference images: folders or CSVs as jaguar-index build took them (ids must match)")
      ->required();
  app.add_option("--backgrounds", backgrounds,
                 "folders of photos for the frames' backgrounds (keep them out of the index); default: grey");
  app.add_option("--frames", frames, "frames to compose")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--min-objects", min_objects, "fewest references in a frame")
      ->capture_default_str()
      ->check(CLI::Range(1, RecognizeOptions::kMaxObjects));
  app.add_option("--max-objects", max_objects, "most references in a frame")
      ->capture_default_str()
      ->check(CLI::Range(1, RecognizeOptions::kMaxObjects));
  app.add_option("--resolution", resolution, "the frames' pixel count, WIDTHxHEIGHT (portrait, as a phone's)")
      ->capture_default_str();
  app.add_option("--backend", backend, "cpu or vulkan")
      ->capture_default_str()
      ->check(CLI::IsMember({"cpu", "vulkan"}));
  app.add_flag("--allow-other-extractor", allow_other,
               "accept the other SIFT implementation than the index's");
  app.add_option("--seed", seed, "seed of the frames")->capture_default_str();
  app.add_option("--json", json_path, "also write the table as JSON to this file");
  double min_recall = 0, min_precision = 0;
  app.add_option("--min-recall", min_recall, "exit 1 when the recall over all frames is below this (0..1)")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--min-precision", min_precision,
                 "exit 1 when the precision over all frames is below this (0..1)")
      ->check(CLI::Range(0.0, 1.0));
  std::string per_frame_path;
  app.add_option(
      "--per-frame", per_frame_path,
      "write a CSV line per frame: frame, objects, overlapping, the references in it, those found, "
      "the wrong answers (ids separated by spaces)");
  std::string preview_path;
  app.add_option("--preview", preview_path,
                 "write the first four frames side by side as a PNG, each reported object outlined (green: "
                 "right, red: wrong)");
  RecognizeOptions all;  // the server's defaults, and its flags (--object-tiles, the retries, ...)
  cli::addRecognizeOptions(app, all);
  CLI11_PARSE(app, argc, argv);

  return tools::runMain("jaguar-eval-objects", [&] {
    cli::finishRecognizeOptions(all);
    if (min_objects > max_objects) throw std::invalid_argument("--min-objects is above --max-objects");
    const tools::Resolution res = tools::parseResolutions(resolution).at(0);
    const IndexFile index = IndexFile::open(index_path);
    std::vector<ImageSource> pool;  // references that are in the index and have a file
    for (const std::string& r : references)
      for (ImageSource& s : listImages(r))
        if (index.find(s.id) >= 0) pool.push_back(std::move(s));
    if (int(pool.size()) < max_objects)
      throw std::invalid_argument(std::to_string(pool.size()) + " of the --references images are in " +
                                  index_path + " (ids must match); --max-objects needs at least " +
                                  std::to_string(max_objects));
    std::vector<std::string> background_files;
    for (const std::string& b : backgrounds) {  // any image files: their names need not be unique ids
      if (!std::filesystem::is_directory(b)) throw std::invalid_argument("--backgrounds: no folder " + b);
      for (const auto& e : std::filesystem::recursive_directory_iterator(b)) {
        std::string ext = e.path().extension().string();
        std::transform(ext.begin(), ext.end(), ext.begin(),
                       [](unsigned char c) { return char(std::tolower(c)); });
        if (e.is_regular_file() &&
            (ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".ppm" || ext == ".webp"))
          background_files.push_back(e.path().string());
      }
    }
    std::sort(background_files.begin(),
              background_files.end());  // the same frames whatever the listing order
    std::unique_ptr<Context> context;
    if (backend == "vulkan") context = std::make_unique<Context>();
    Recognizer recognizer(index, context.get(),
                          allow_other ? ExtractorPolicy::AllowOther : ExtractorPolicy::RequireSame);
    std::printf("jaguar-eval-objects: %d frames at %s, %d to %d of %zu references each, backend %s\n", frames,
                res.name().c_str(), min_objects, max_objects, pool.size(),
                context ? tools::describe(context->device()).c_str() : "cpu");
    all.objects = 0;
    std::map<std::string, Tally> tallies;  // "n objects, apart|overlapping", and "all"
    std::map<std::string, cv::Mat> decoded;
    const auto image = [&](const std::string& path) -> const cv::Mat& {
      cv::Mat& m = decoded[path];
      if (m.empty()) m = cv::imread(path, cv::IMREAD_COLOR);
      if (m.empty()) throw std::runtime_error("cannot read " + path);
      return m;
    };
    std::vector<cv::Mat> previews;
    std::ofstream per_frame;
    if (!per_frame_path.empty()) {
      per_frame.open(per_frame_path);
      if (!per_frame) throw std::runtime_error("cannot write " + per_frame_path);
      per_frame << "frame,objects,overlapping,references,found,wrong\n";
    }
    ProgressBar bar("frames", "frames");
    for (int f = 0; f < frames; ++f) {
      synth::Rng rng(seed * 1000003 + uint64_t(f));
      const int n = int(rng.uniformInt(min_objects, max_objects));
      std::vector<size_t> chosen;
      while (int(chosen.size()) < n) {
        const size_t pick = size_t(rng.uniformInt(0, int64_t(pool.size()) - 1));
        if (std::find(chosen.begin(), chosen.end(), pick) == chosen.end()) chosen.push_back(pick);
      }
      std::vector<cv::Mat> objects;
      for (size_t c : chosen) objects.push_back(image(pool[c].path));
      // Composed at twice the frame's size and downscaled, as a camera averages its pixels.
      synth::ComposeOptions compose;
      compose.size = cv::Size(2 * res.width, 2 * res.height);
      compose.overlap = f % 2 ? 0.3 : 0.0;
      const cv::Mat background =
          background_files.empty()
              ? cv::Mat()
              : image(background_files[size_t(rng.uniformInt(0, int64_t(background_files.size()) - 1))]);
      const synth::ComposedFrame composed = synth::composeFrame(objects, background, compose, rng.next());
      cv::Mat frame;
      cv::resize(composed.image, frame, cv::Size(res.width, res.height), 0, 0, cv::INTER_AREA);
      // A phone camera: its exposure, a little defocus, sensor noise, JPEG.
      synth::Degradation camera;
      camera.gain = rng.uniform(0.75, 1.15);
      camera.bias = rng.uniform(-10, 10);
      camera.blur_sigma = rng.uniform(0, 1.0);
      camera.noise_sigma = 2;
      camera.jpeg_quality = 90;
      camera.seed = uint64_t(f) + 1;
      frame = synth::degrade(frame, camera);
      const cv::Matx33d down(0.5, 0, -0.25, 0, 0.5, -0.25, 0, 0, 1);  // x' = (x + 0.5) / 2 - 0.5
      std::vector<Placed> truth;
      for (int i = 0; i < n; ++i) {
        const cv::Mat& o = objects[size_t(i)];
        Placed p{pool[chosen[size_t(i)]].id, {}};
        for (const cv::Point2f c : pixelCorners(o.size())) {
          const cv::Point2d q = synth::applyHomography(down * composed.H[size_t(i)], c);
          p.outline.emplace_back(float(q.x), float(q.y));
        }
        truth.push_back(std::move(p));
      }
      const auto t0 = std::chrono::steady_clock::now();
      const Recognition r = recognizer.recognize(frame, all);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      std::vector<Recognition::Match> reported;
      if (r.match) reported.push_back(*r.match);
      reported.insert(reported.end(), r.others.begin(), r.others.end());
      const std::vector<bool> right = judge(truth, reported);
      const int correct = int(std::count(right.begin(), right.end(), true));
      if (per_frame.is_open()) {
        const auto ids = [](std::string& list, const std::string& id) {
          list += (list.empty() ? "" : " ") + id;
        };
        std::string in, found, wrong;
        for (const Placed& p : truth) ids(in, p.id);
        for (size_t i = 0; i < reported.size(); ++i) ids(right[i] ? found : wrong, reported[i].id);
        per_frame << f << "," << n << "," << (compose.overlap > 0) << "," << in << "," << found << ","
                  << wrong << "\n";
      }
      if (!preview_path.empty() && previews.size() < 4) {
        cv::Mat shown = frame.clone();
        for (size_t i = 0; i < reported.size(); ++i) {
          std::vector<cv::Point> quad;
          for (const cv::Point2f& p : reported[i].corners)
            quad.emplace_back(int(std::lround(p.x)), int(std::lround(p.y)));
          cv::polylines(shown, quad, true, right[i] ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 0, 255), 2,
                        cv::LINE_AA);
        }
        previews.push_back(shown);
      }
      for (const std::string& key :
           {std::to_string(n) + " objects, " + (compose.overlap > 0 ? "overlapping" : "apart"),
            std::string("all")}) {
        Tally& t = tallies[key];
        ++t.frames;
        t.objects += n;
        t.reported += int(reported.size());
        t.correct += correct;
        t.frames_complete += correct == n && int(reported.size()) == n;
        t.ms += ms;
      }
      bar(size_t(f + 1), size_t(frames));
    }
    std::vector<std::vector<std::string>> table = {
        {"frames", "count", "objects", "found", "wrong", "recall", "precision", "all found", "ms per frame"}};
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& [key, t] : tallies) {
      table.push_back({key, std::to_string(t.frames), std::to_string(t.objects), std::to_string(t.correct),
                       std::to_string(t.reported - t.correct), tools::fixed(100 * t.recall(), 1) + "%",
                       tools::fixed(100 * t.precision(), 1) + "%",
                       tools::fixed(100.0 * t.frames_complete / t.frames, 1) + "%",
                       tools::fixed(t.ms / t.frames, 1)});
      rows.push_back({{"group", key},
                      {"frames", t.frames},
                      {"objects", t.objects},
                      {"found", t.correct},
                      {"wrong", t.reported - t.correct},
                      {"recall", t.recall()},
                      {"precision", t.precision()},
                      {"frames_all_found", t.frames_complete},
                      {"ms_per_frame", t.ms / t.frames}});
    }
    std::printf("\n");
    tools::printTable(table);
    if (!preview_path.empty()) {
      cv::Mat row;
      cv::hconcat(previews, row);
      if (!cv::imwrite(preview_path, row)) throw std::runtime_error("cannot write " + preview_path);
      std::printf("preview: %s\n", preview_path.c_str());
    }
    if (context) tools::requireCleanValidation(*context);
    if (!json_path.empty())
      tools::writeJson(json_path, {{"index", index_path},
                                   {"references", pool.size()},
                                   {"resolution", res.name()},
                                   {"backend", context ? context->device().name : std::string("cpu")},
                                   {"seed", seed},
                                   {"rows", rows}});
    const Tally& total = tallies["all"];
    if (total.recall() < min_recall || total.precision() < min_precision) {
      std::fprintf(stderr, "jaguar-eval-objects: recall %.3f and precision %.3f; required %.3f and %.3f\n",
                   total.recall(), total.precision(), min_recall, min_precision);
      return 1;
    }
    return 0;
  });
}
