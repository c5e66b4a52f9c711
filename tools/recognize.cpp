// jaguar-recognize: the server's recognition pipeline on image files, from the command line.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <memory>

#include "host/answer_json.hpp"
#include "host/recognize_options.hpp"
#include "index_builder/index_file.hpp"
#include "pipeline/allocator.hpp"
#include "recognition/recognizer.hpp"
#include "runtime/context.hpp"
#include "tools/common/tool_common.hpp"

using namespace jaguar;

namespace {

// The server's answer (host/answer_json.hpp) with the image's path first.
std::string resultJson(const std::string& image, const Recognition& r, bool every_object) {
  nlohmann::json j = {{"image", image}};
  j.update(recognitionJson(r, every_object));
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();  // pipeline/allocator.hpp: SIFT's buffers are reused, not faulted in again
  CLI::App app{
      "jaguar-recognize: which reference of an index each image shows, where its corners lie, and the time "
      "of each "
      "stage (the server's pipeline, from the command line).\n"
      "Device: JAGUAR_VK_DEVICE (index or name); validation: JAGUAR_VK_VALIDATION=1."};
  app.set_version_flag("--version", "jaguar-recognize " JAGUAR_VERSION);
  std::string index_path, backend = "auto";
  std::vector<std::string> images;
  RecognizeOptions options;
  bool allow_other = false, json = false;
  app.add_option("--index", index_path, "index file (jaguar-index build)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("images", images, "JPEG or PNG files")->required()->check(CLI::ExistingFile);
  app.add_option("--backend", backend,
                 "vulkan, cpu, or auto: the extractor the index was built with where possible (vulkan needs "
                 "a device)")
      ->capture_default_str()
      ->check(CLI::IsMember({"vulkan", "cpu", "auto"}));
  std::string mode = modeName(options.shortlist.mode);
  app.add_option(
         "--mode", mode,
         "shortlist: voting (the index's vocabulary; paper where it has none) or paper (Fisher vectors)")
      ->capture_default_str()
      ->check(CLI::IsMember({"voting", "paper"}));
  app.add_option("--k", options.shortlist.k, "shortlist candidates verified")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  app.add_option("--min-inliers", options.verify.min_inliers, "RANSAC inliers to accept a match")
      ->capture_default_str()
      ->check(CLI::Range(4, 100000));
  std::string objects = "1";
  app.add_option("--objects", objects,
                 "objects to find in each image: 1 (the best match), a count up to 16, or all (as the "
                 "server's ?objects=)")
      ->capture_default_str();
  app.add_flag(
      "--allow-other-extractor", allow_other,
      "accept the other SIFT implementation than the index was built with (descriptors are interchangeable)");
  app.add_flag("--json-lines", json,
               "one JSON object per image on stdout, a line each (the server's response shape)");
  cli::addRecognizeOptions(app, options);
  CLI11_PARSE(app, argc, argv);

  return tools::runMain("jaguar-recognize", [&] {
    options.shortlist.mode = parseMode(mode);
    try {
      options.objects = parseObjects(objects);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(std::string("--objects: ") + e.what());
    }
    cli::finishRecognizeOptions(options);
    const IndexFile index = IndexFile::open(index_path);  // checksums too, as the server does
    if (backend == "auto") backend = index.model().features.extractor == "vulkan-sift" ? "vulkan" : "cpu";
    std::unique_ptr<Context> context;
    if (backend == "vulkan") context = std::make_unique<Context>();
    Recognizer recognizer(index, context.get(),
                          allow_other ? ExtractorPolicy::AllowOther : ExtractorPolicy::RequireSame);
    if (!json)
      std::printf("index %s: %zu references; backend %s%s\n", index_path.c_str(), index.size(),
                  backend.c_str(), context ? (" (" + context->device().name + ")").c_str() : "");
    int failures = 0;
    for (const std::string& path : images) {
      std::ifstream in(path, std::ios::binary);
      const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), {});
      try {
        const Recognition r = recognizer.recognize(std::span<const uint8_t>(bytes), options);
        if (json) {
          std::printf("%s\n", resultJson(path, r, options.objects != 1).c_str());
          continue;
        }
        std::printf("%s: ", path.c_str());
        if (r.match) {
          const auto& m = *r.match;
          std::printf("%s (%s), %d inliers, corners", m.id.c_str(), m.name.c_str(), m.inliers);
          for (const auto& c : m.corners) std::printf(" (%.1f, %.1f)", c.x, c.y);
          std::printf(", size %dx%d", m.width, m.height);
          if (r.retried)
            std::printf(" (found by a retry at %gx of the frame%s)", r.scale,
                        r.equalised ? ", equalised" : "");
          else if (r.fisher)
            std::printf(" (found by the Fisher-vector retry)");
          std::printf("\n");
          for (const auto& o : r.others) {
            std::printf("  and %s (%s), %d inliers, corners", o.id.c_str(), o.name.c_str(), o.inliers);
            for (const auto& c : o.corners) std::printf(" (%.1f, %.1f)", c.x, c.y);
            std::printf("\n");
          }
        } else {
          std::printf("no match (%d features, %zu candidates)\n", r.features, r.candidates.size());
        }
        std::printf("  ms:");
        for (const StageTime& t : r.times) std::printf(" %s %.1f", t.label.c_str(), t.ms);
        if (!r.device_times.empty()) std::printf("; device:");
        for (const StageTime& t : r.device_times) std::printf(" %s %.1f", t.label.c_str(), t.ms);
        std::printf("\n");
      } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "jaguar-recognize: %s: %s\n", path.c_str(), e.what());
        ++failures;
      }
    }
    if (context) tools::requireCleanValidation(*context);
    return failures ? 1 : 0;
  });
}
