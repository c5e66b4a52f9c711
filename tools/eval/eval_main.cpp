// jaguar-eval: recognition accuracy against an index on labelled query photos, per query
// resolution and shortlist length K (the paper's Figures 4 and 5), with precision, the no-match
// rate on objects not in the index, and corner error where the truth is known.
#include <CLI/CLI.hpp>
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
#include <sstream>

#include "host/recognize_options.hpp"
#include "index_builder/builder.hpp"
#include "index_builder/index_file.hpp"
#include "index_builder/progress.hpp"
#include "pipeline/allocator.hpp"
#include "recognition/recognizer.hpp"
#include "tools/common/labelled_queries.hpp"
#include "tools/common/plot.hpp"
#include "tools/common/tool_common.hpp"
#include "tools/eval/gallery.hpp"
#include "tools/eval/metrics.hpp"

using namespace jaguar;

namespace {

std::vector<int> parseKs(const std::string& s) {
  std::vector<int> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    const auto dash = item.find('-');
    const int a = std::stoi(item.substr(0, dash)),
              b = dash == std::string::npos ? a : std::stoi(item.substr(dash + 1));
    for (int k = a; k <= b; ++k) out.push_back(k);
  }
  if (out.empty() || *std::min_element(out.begin(), out.end()) < 1)
    throw std::invalid_argument("--k: values must be >= 1 (e.g. 1,5,10 or 1-10)");
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::string percent(double v) { return tools::fixed(100 * v, 1) + "%"; }

}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();  // pipeline/allocator.hpp: SIFT's buffers are reused, not faulted in again
  CLI::App app{
      "jaguar-eval: recognition accuracy of an index on labelled query photos, per resolution and shortlist "
      "length K: accuracy (queries of indexed objects answered with their reference), precision (accepted "
      "answers that are right), no-match rate (queries of objects not in the index answered with nothing), "
      "shortlist recall (the reference among the first K), corner error (px, where the CSV gives corners)."};
  app.set_version_flag("--version", "jaguar-eval " JAGUAR_VERSION);
  std::string index_path, queries_path, backend = "cpu", json_path, csv_path, plot_path;
  std::string ks = "1-10", resolutions = "200x267,300x400,400x533";
  int min_inliers = RecognizeOptions{}.verify.min_inliers, threads = 1, limit = 0, jpeg_quality = 0;
  app.add_option("--index", index_path, "index file")->required()->check(CLI::ExistingFile);
  app.add_option(
         "--queries", queries_path,
         "CSV query,reference[,x0,y0,...,x3,y3] (paths relative to its folder; reference an index id, a "
         "reference's file name, or none)")
      ->required()
      ->check(CLI::ExistingFile);
  bool allow_other = false;
  app.add_flag("--allow-other-extractor", allow_other,
               "accept the other SIFT implementation than the index was built with (descriptors are "
               "interchangeable)");
  app.add_option("--k", ks, "shortlist lengths: a list and/or ranges (1,5,10 or 1-10)")
      ->capture_default_str();
  app.add_option("--resolutions", resolutions, "query sizes (pixel counts; aspect kept)")
      ->capture_default_str();
  app.add_option("--backend", backend, "cpu or vulkan")
      ->capture_default_str()
      ->check(CLI::IsMember({"cpu", "vulkan"}));
  app.add_option("--min-inliers", min_inliers, "RANSAC inliers an answer needs")
      ->capture_default_str()
      ->check(CLI::Range(4, 100000));  // the recognizer keeps every candidate with >= 4
  app.add_option("--threads", threads, "recognizers at once (each with its own buffers)")
      ->capture_default_str();
  app.add_option("--limit", limit, "only the first N queries (0: all)")->capture_default_str();
  app.add_option("--jpeg-quality", jpeg_quality,
                 "re-encode each resized query as JPEG at this quality, as the "
                 "AR client sends it (0: no)")
      ->capture_default_str()
      ->check(CLI::Range(0, 100));
  std::string mode_names = "voting,paper";
  app.add_option(
         "--mode", mode_names,
         "shortlists to evaluate, side by side: voting (the inverted file), paper (Fisher vectors), or "
         "both")
      ->capture_default_str();
  RecognizeOptions tuning;
  std::string checked = "on";
  app.add_option("--vote-check", checked,
                 "voting: check votes against the reference descriptors (on), or plain tf-idf (off)")
      ->capture_default_str()
      ->check(CLI::IsMember({"on", "off"}));
  app.add_option(
         "--vote-distance", tuning.shortlist.votes.max_distance,
         "voting: largest descriptor distance of a checked vote (where the index has no signatures, or "
         "--vote-signatures off)")
      ->capture_default_str();
  std::string signatures = "on";
  app.add_option("--vote-signatures", signatures,
                 "voting: check votes by the index's Hamming signatures (on), or by the descriptors (off)")
      ->capture_default_str()
      ->check(CLI::IsMember({"on", "off"}));
  app.add_option("--vote-hamming", tuning.shortlist.votes.max_hamming,
                 "voting: most differing bits (of 64) of a vote checked by signatures")
      ->capture_default_str()
      ->check(CLI::Range(0, 64));
  app.add_option("--vote-alternatives", tuning.shortlist.word_alternatives,
                 "voting: words looked up per frame feature")
      ->capture_default_str();
  std::string normalise = tuning.shortlist.votes.normalise ? "on" : "off";
  app.add_option("--vote-normalise", normalise, "voting: scale checked scores by 1/sqrt(|histogram|)")
      ->capture_default_str()
      ->check(CLI::IsMember({"on", "off"}));
  std::string geometry = tuning.shortlist.votes.geometry ? "on" : "off";
  app.add_option("--vote-geometry", geometry,
                 "voting: re-rank the best references by the votes agreeing on rotation and scale change")
      ->capture_default_str()
      ->check(CLI::IsMember({"on", "off"}));
  app.add_option("--vote-spatial", tuning.shortlist.votes.spatial,
                 "voting: the best N re-ranked by the RANSAC inliers of their votes (0: off)")
      ->capture_default_str();
  app.add_option("--vote-spatial-iterations", tuning.shortlist.votes.spatial_iterations,
                 "voting: RANSAC iterations per candidate of --vote-spatial")
      ->capture_default_str();
  cli::addRecognizeOptions(app, tuning);
  app.add_option("--guided-radius", tuning.verify.guided.radius_px,
                 "guided matching: pairing radius (frame pixels)")
      ->capture_default_str();
  app.add_option("--guided-distance", tuning.verify.guided.max_distance,
                 "guided matching: largest descriptor distance of a pair")
      ->capture_default_str();
  app.add_option("--vote-rerank", tuning.shortlist.votes.rerank,
                 "voting: references re-ranked by --vote-geometry")
      ->capture_default_str();
  app.add_option("--vote-angle-bins", tuning.shortlist.votes.angle_bins,
                 "voting: rotation bins of --vote-geometry")
      ->capture_default_str();
  app.add_option("--vote-scale-step", tuning.shortlist.votes.scale_step,
                 "voting: log2 scale-change bin width of --vote-geometry")
      ->capture_default_str();
  bool by_prefix = false;
  app.add_flag("--group-by-prefix", by_prefix,
               "also report each group of queries whose file names share the part before the first '_' "
               "(queries/smvs: Canon_*, Droid_*)");
  bool lsh = false;
  app.add_flag("--lsh", lsh,
               "LSH for the shortlist at any index size (default: exact below 200k references)");
  app.add_option("--json", json_path, "write the results as JSON");
  app.add_option("--csv", csv_path, "write the results as CSV");
  app.add_option("--plot", plot_path, "write accuracy against K per resolution as a PNG");
  std::string per_query_path, gallery_path;
  std::vector<std::string> reference_sources;
  int gallery_rows = 12;
  app.add_option(
      "--gallery", gallery_path,
      "write the failures at the largest resolution and the smallest K as a PNG: query, the reference "
      "answered, the true reference");
  app.add_option("--references", reference_sources,
                 "where the gallery finds reference images: the folders or CSVs the index was built from "
                 "(repeatable)");
  app.add_option("--gallery-rows", gallery_rows, "failures shown in the gallery")
      ->capture_default_str()
      ->check(CLI::Range(1, 200));
  app.add_option("--per-query", per_query_path,
                 "write one CSV line per query and resolution: the answer at the largest K, its inliers, the "
                 "truth's rank in the shortlist and its inliers, the first try's most inliers, the retries "
                 "taken and whether the answer was accepted on its votes (1; 0: by 2-NN matching, by the "
                 "paper's shortlist, or no answer)");
  CLI11_PARSE(app, argc, argv);

  return tools::runMain("jaguar-eval", [&] {
    const std::vector<tools::Resolution> res = tools::parseResolutions(resolutions);
    const std::vector<int> k_list = parseKs(ks);
    const int k_max = k_list.back();
    const IndexFile index = IndexFile::open(index_path);  // checksums too, as everywhere an index answers
    bool labelled = false;
    std::vector<tools::LabelledQuery> queries = tools::readQueries({queries_path}, labelled);
    if (!labelled) throw std::invalid_argument("--queries must be a labelled CSV");
    if (limit > 0 && size_t(limit) < queries.size()) queries.resize(size_t(limit));
    // Labels: an id, or a reference's name (the file name, for folders indexed with jaguar-index).
    std::map<std::string, std::string> by_name;
    for (size_t i = 0; i < index.size(); ++i) by_name.emplace(index.reference(i).name, index.reference(i).id);
    for (tools::LabelledQuery& q : queries) {
      if (q.reference.empty() || index.find(q.reference) >= 0) continue;
      const auto it = by_name.find(q.reference);
      if (it == by_name.end())
        throw std::invalid_argument(
            queries_path + ": reference \"" + q.reference + "\" of " + q.path +
            " is neither an id nor a name in the index (use none for objects not in it)");
      q.reference = it->second;
    }

    std::string device = "CPU (OpenCV SIFT, Eigen, OpenCV matcher)";
    std::unique_ptr<Context> context;
    if (backend == "vulkan") {
      context = std::make_unique<Context>();
      device = tools::describe(context->device());
    }
    std::vector<std::unique_ptr<Recognizer>> recognizers;
    for (int t = 0; t < std::max(1, threads); ++t)
      recognizers.push_back(std::make_unique<Recognizer>(
          index, context.get(), allow_other ? ExtractorPolicy::AllowOther : ExtractorPolicy::RequireSame));
    RecognizeOptions options = tuning;
    options.shortlist.checked_votes = checked == "on";
    options.shortlist.votes.signatures = signatures == "on";
    options.shortlist.votes.normalise = normalise == "on";
    options.shortlist.votes.geometry = geometry == "on";
    options.shortlist.k = k_max;
    options.verify.min_inliers = 4;  // every candidate's inliers are kept; thresholds applied below
    if (lsh) options.shortlist.exact_search_below = 0;
    cli::finishRecognizeOptions(options);  // a bad --retry-scale or --vote-* value, before any work
    std::vector<RecognitionMode> modes;
    {
      std::stringstream in(mode_names);
      for (std::string m; std::getline(in, m, ',');) modes.push_back(parseMode(m));
      if (modes.empty()) throw std::invalid_argument("--mode: give voting, paper or both");
    }
    if (std::find(modes.begin(), modes.end(), RecognitionMode::Voting) != modes.end() && !index.vocabulary())
      throw std::invalid_argument(index_path +
                                  " has no vocabulary for --mode voting: add one with jaguar-index vocab");
    // The group of a query: its file name's part before the first '_' (empty: none).
    const auto groupOf = [](const std::string& path) {
      const std::string name = std::filesystem::path(path).filename().string();
      const auto u = name.find('_');
      return u == std::string::npos ? std::string() : name.substr(0, u);
    };
    std::printf("jaguar-eval: %zu queries from %s against %zu references (%s); backend %s: %s\n",
                queries.size(), queries_path.c_str(), index.size(), index_path.c_str(), backend.c_str(),
                device.c_str());

    struct Row {
      RecognitionMode mode;
      std::string group;  // empty: all queries
      tools::Resolution resolution;
      int k;
      eval::Summary summary;
    };
    std::vector<Row> rows;
    std::map<std::string, double> ms_per_query;
    std::vector<eval::QueryResult> largest;  // the first mode's at the largest resolution: the gallery
    int64_t largest_pixels = -1;
    std::ofstream per_query;
    if (!per_query_path.empty()) {
      per_query.open(per_query_path);
      per_query << "mode,resolution,query,truth,answer,answer_inliers,truth_rank,truth_inliers,first_best_"
                   "inliers,tries,by_votes\n";
    }
    const auto rowName = [&](RecognitionMode m, const tools::Resolution& r) {
      return modes.size() > 1 ? std::string(modeName(m)) + " " + r.name() : r.name();
    };
    // Each query is read and resized once per resolution and recognised in every mode; rows are
    // gathered per mode so that the tables list mode by mode.
    std::vector<std::vector<Row>> rows_of(modes.size());
    for (const tools::Resolution& r : res) {
      std::vector<std::vector<eval::QueryResult>> results(modes.size(),
                                                          std::vector<eval::QueryResult>(queries.size()));
      std::vector<std::vector<double>> ms(modes.size(), std::vector<double>(queries.size()));
      ProgressBar bar(r.name(), "queries");
      forEachWithProgress(queries.size(), int(recognizers.size()), bar, [&](size_t i, int thread) {
        Recognizer& recognizer = *recognizers[size_t(thread)];
        const tools::LabelledQuery& q = queries[i];
        cv::Mat img = cv::imread(q.path, cv::IMREAD_COLOR);
        if (img.empty()) throw std::runtime_error("cannot read the query " + q.path);
        double sx = 1, sy = 1;
        img = tools::resizeToPixels(img, r, sx, sy);
        if (jpeg_quality > 0) {
          std::vector<uint8_t> bytes;
          cv::imencode(".jpg", img, bytes, {cv::IMWRITE_JPEG_QUALITY, jpeg_quality});
          img = cv::imdecode(bytes, cv::IMREAD_COLOR);
        }
        std::optional<std::array<cv::Point2d, 4>> true_corners;
        if (q.corners) {
          std::array<cv::Point2d, 4> c;
          for (size_t j = 0; j < 4; ++j)
            c[j] = {((*q.corners)[j].x + 0.5) * sx - 0.5, ((*q.corners)[j].y + 0.5) * sy - 0.5};
          true_corners = c;
        }
        for (size_t m = 0; m < modes.size(); ++m) {
          RecognizeOptions o = options;
          o.shortlist.mode = modes[m];
          const auto t0 = std::chrono::steady_clock::now();
          // The retries are evaluated per K below, from their shortlists.
          const Recognition rec = recognizer.recognize(img, o.withoutRetries());
          ms[m][i] = msSince(t0);
          eval::QueryResult& out = results[m][i];
          out.truth = q.reference;
          out.true_corners = true_corners;
          for (const Recognition::Candidate& c : rec.candidates)
            out.candidates.push_back({c.id, c.inliers, c.corners, c.by_votes});
          // The retries' shortlists, taken per K by eval::answered; a retry is not needed when
          // the tries before it answer at the smallest K already (then they answer at every K).
          if (rec.mode == RecognitionMode::Voting)
            for (const RetryStep& step : o.retry.steps()) {
              if (eval::answered(out, k_list.front(), min_inliers)) break;
              const Recognition again = recognizer.retry(img, o, step);
              if (again.scale == 0) continue;
              out.retries.emplace_back();
              for (const Recognition::Candidate& c : again.candidates)
                out.retries.back().push_back({c.id, c.inliers, c.corners});
            }
        }
      });
      for (size_t m = 0; m < modes.size(); ++m) {
        const RecognitionMode mode = modes[m];
        double total = 0;
        for (double t : ms[m]) total += t;
        ms_per_query[rowName(mode, r)] = total / double(std::max<size_t>(1, queries.size()));
        for (int k : k_list)
          rows_of[m].push_back({mode, "", r, k, eval::summarize(results[m], k, min_inliers)});
        if (by_prefix) {
          std::map<std::string, std::vector<eval::QueryResult>> groups;
          for (size_t i = 0; i < queries.size(); ++i)
            if (const std::string g = groupOf(queries[i].path); !g.empty())
              groups[g].push_back(results[m][i]);
          for (const auto& [g, subset] : groups)
            for (int k : k_list)
              rows_of[m].push_back({mode, g, r, k, eval::summarize(subset, k, min_inliers)});
        }
        if (m == 0 && int64_t(r.width) * r.height > largest_pixels) {
          largest_pixels = int64_t(r.width) * r.height;
          largest = results[m];
        }
        if (per_query.is_open()) {
          for (size_t i = 0; i < queries.size(); ++i) {
            const eval::QueryResult& q = results[m][i];
            const eval::CandidateResult* a = eval::answered(q, k_max, min_inliers);
            int rank = -1, truth_inliers = 0, first_best = 0;
            for (const eval::CandidateResult& c : q.candidates) first_best = std::max(first_best, c.inliers);
            for (size_t j = 0; j < q.candidates.size(); ++j)
              if (q.candidates[j].id == q.truth) {
                rank = int(j);
                truth_inliers = q.candidates[j].inliers;
                break;
              }
            per_query << modeName(mode) << "," << r.name() << "," << tools::csvField(queries[i].path) << ","
                      << (q.truth.empty() ? "none" : q.truth) << "," << (a ? a->id : "") << ","
                      << (a ? a->inliers : 0) << "," << rank << "," << truth_inliers << "," << first_best
                      << "," << q.retries.size() << "," << (a && a->by_votes ? 1 : 0) << "\n";
          }
          if (!per_query) throw std::runtime_error("cannot write " + per_query_path);
        }
      }
    }
    for (std::vector<Row>& of : rows_of) rows.insert(rows.end(), of.begin(), of.end());

    // Accuracy by K (rows) and resolution (columns), then the details at the smallest and largest K.
    std::vector<std::vector<std::string>> pivot = {{"K"}};
    for (RecognitionMode m : modes)
      for (const tools::Resolution& r : res) pivot[0].push_back(rowName(m, r));
    for (int k : k_list) {
      std::vector<std::string> line = {std::to_string(k)};
      for (const Row& row : rows)
        if (row.k == k && row.group.empty()) line.push_back(percent(row.summary.accuracy()));
      pivot.push_back(line);
    }
    std::printf(
        "\ntop-1 accuracy (queries of indexed objects answered with their reference), min_inliers %d:\n",
        min_inliers);
    tools::printTable(pivot);
    std::vector<std::vector<std::string>> detail = {{"mode", "queries of", "resolution", "K", "accuracy",
                                                     "precision", "no-match (none)", "shortlist recall",
                                                     "corner err px", "queries", "ms/query"}};
    for (const Row& row : rows) {
      if (row.k != k_list.front() && row.k != k_max) continue;
      const eval::Summary& s = row.summary;
      const double ce = s.medianCornerError();
      detail.push_back(
          {modeName(row.mode), row.group.empty() ? "all" : row.group + "_*", row.resolution.name(),
           std::to_string(row.k), percent(s.accuracy()), percent(s.precision()),
           s.none ? percent(s.noMatchRate()) + " of " + std::to_string(s.none) : "-",
           percent(s.shortlistRecall()), std::isnan(ce) ? "-" : tools::fixed(ce, 2),
           std::to_string(s.queries), tools::fixed(ms_per_query[rowName(row.mode, row.resolution)], 1)});
    }
    std::printf("\n");
    tools::printTable(detail);
    std::printf(
        "(ms/query: one recognition with K = %d, %d thread(s); corner error: median over correct answers)\n",
        k_max, std::max(1, threads));

    if (!csv_path.empty()) {
      std::ofstream f(csv_path);
      f << "mode,group,resolution,k,accuracy,precision,no_match_rate,shortlist_recall,corner_error_px,"
           "queries,in_index,"
           "none\n";
      for (const Row& row : rows) {
        const eval::Summary& s = row.summary;
        f << modeName(row.mode) << "," << row.group << "," << row.resolution.name() << "," << row.k << ","
          << s.accuracy() << "," << s.precision() << "," << s.noMatchRate() << "," << s.shortlistRecall()
          << "," << s.medianCornerError() << "," << s.queries << "," << s.in_index << "," << s.none << "\n";
      }
      if (!f) throw std::runtime_error("cannot write " + csv_path);
    }
    if (!json_path.empty()) {
      nlohmann::json results = nlohmann::json::array();
      for (const Row& row : rows) {
        const eval::Summary& s = row.summary;
        const double ce = s.medianCornerError();
        results.push_back({{"mode", modeName(row.mode)},
                           {"group", row.group},
                           {"resolution", row.resolution.name()},
                           {"k", row.k},
                           {"accuracy", s.accuracy()},
                           {"precision", s.precision()},
                           {"no_match_rate", s.none ? nlohmann::json(s.noMatchRate()) : nlohmann::json()},
                           {"shortlist_recall", s.shortlistRecall()},
                           {"corner_error_px", std::isnan(ce) ? nlohmann::json() : nlohmann::json(ce)},
                           {"queries", s.queries},
                           {"in_index", s.in_index},
                           {"none", s.none}});
      }
      tools::writeJson(json_path, {{"device", device},
                                   {"index", index_path},
                                   {"references", index.size()},
                                   {"queries_file", queries_path},
                                   {"min_inliers", min_inliers},
                                   {"results", results}});
    }
    if (!gallery_path.empty()) {
      std::map<std::string, std::string> image_of;  // id -> path
      for (const std::string& src : reference_sources)
        for (const ImageSource& i : listImages(src)) image_of[i.id] = i.path;
      const auto reference = [&](const std::string& id) {
        const auto it = image_of.find(id);
        return it == image_of.end() ? cv::Mat() : cv::imread(it->second, cv::IMREAD_COLOR);
      };
      const int k = k_list.front();
      std::vector<eval::GalleryRow> shown;
      size_t failures = 0;
      for (size_t i = 0; i < largest.size(); ++i) {
        const eval::QueryResult& q = largest[i];
        const eval::CandidateResult* a = eval::answered(q, k, min_inliers);
        const std::string answered = a ? a->id : "";
        if (answered == q.truth) continue;
        ++failures;
        if (shown.size() >= size_t(gallery_rows)) continue;
        eval::GalleryRow g;
        g.query = cv::imread(queries[i].path, cv::IMREAD_COLOR);
        g.query_label = std::filesystem::path(queries[i].path).filename().string();
        if (a) {
          g.predicted = reference(answered);
          g.predicted_label = answered + " (" + std::to_string(a->inliers) + " inliers)";
        } else {
          g.predicted_label = "no match";
        }
        if (!q.truth.empty()) g.truth = reference(q.truth);
        g.truth_label = q.truth.empty() ? "none (not indexed)" : q.truth;
        shown.push_back(std::move(g));
      }
      eval::writeGallery(gallery_path,
                         std::to_string(failures) + " failures of " + std::to_string(largest.size()) +
                             " queries at K = " + std::to_string(k) + ", " + modeName(modes.front()) +
                             "; the first " + std::to_string(shown.size()) + "\n" +
                             std::filesystem::path(queries_path).filename().string() + " against " +
                             std::to_string(index.size()) + " references",
                         shown);
    }
    if (!plot_path.empty()) {
      std::vector<tools::Series> series;
      for (RecognitionMode m : modes)
        for (const tools::Resolution& r : res) {
          tools::Series s{rowName(m, r), {}, {}};
          for (const Row& row : rows)
            if (row.mode == m && row.group.empty() && row.resolution.name() == r.name()) {
              s.x.push_back(row.k);
              s.y.push_back(100 * row.summary.accuracy());
            }
          series.push_back(s);
        }
      tools::PlotOptions po;
      po.title = "Recognition accuracy, " + std::to_string(index.size()) + " references, " +
                 std::to_string(queries.size()) + " queries";
      po.x_label = "K (candidates verified)";
      po.y_label = "top-1 accuracy (%)";
      po.x_min = 1;
      po.x_max = std::max(2, k_max);
      po.y_min = 0;
      po.y_max = 100;
      po.integer_x = true;
      tools::writeLinePlot(plot_path, series, po);
    }
    return 0;
  });
}
