// jaguar-bench stream: what a deploying developer measures before going live. A stream of
// frames of many sizes and shapes (as phones of several kinds send them) through the real
// jaguar-server, per backend: the time from start to ready, cold and with the pipeline cache
// file, then every frame's latency (p50, p99, max) and the device kernels made after ready.
#include "tools/bench_stream.hpp"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

#include "tools/bench_server.hpp"
#include "tools/common/labelled_queries.hpp"
#include "tools/common/tool_common.hpp"

// After Eigen: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

#include <nlohmann/json.hpp>

namespace jaguar::bench {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

struct Frame {
  std::string jpeg, reference;
  cv::Size size;
};

// The photo's centre cut to the size's aspect ratio, resized to it, JPEG at quality 90.
std::string cutFrame(const cv::Mat& photo, cv::Size size) {
  const double want = double(size.width) / size.height, have = double(photo.cols) / photo.rows;
  cv::Rect crop(0, 0, photo.cols, photo.rows);
  if (have > want) {
    crop.width = std::max(1, int(std::lround(photo.rows * want)));
    crop.x = (photo.cols - crop.width) / 2;
  } else {
    crop.height = std::max(1, int(std::lround(photo.cols / want)));
    crop.y = (photo.rows - crop.height) / 2;
  }
  cv::Mat resized;
  const bool smaller = size.width <= crop.width;
  cv::resize(photo(crop), resized, size, 0, 0, smaller ? cv::INTER_AREA : cv::INTER_LINEAR);
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", resized, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90});
  return std::string(jpeg.begin(), jpeg.end());
}

std::vector<cv::Size> parseSizes(const std::string& list) {
  std::vector<cv::Size> out;
  std::stringstream in(list);
  std::string item;
  while (std::getline(in, item, ',')) {
    int w = 0, h = 0;
    char x = 0;
    std::stringstream s(item);
    if (!(s >> w >> x >> h) || x != 'x' || w < 16 || h < 16)
      throw std::invalid_argument("--sizes: \"" + item + "\" is not WIDTHxHEIGHT (16 or more each)");
    out.emplace_back(w, h);
  }
  if (out.empty()) throw std::invalid_argument("--sizes is empty");
  return out;
}

// A counter's value in a Prometheus text page (0 when absent).
double metric(const std::string& page, const std::string& name) {
  const size_t at = page.find("\n" + name + " ");
  return at == std::string::npos ? 0 : std::atof(page.c_str() + at + name.size() + 2);
}

struct StreamRow {
  std::string backend;
  double cold_s = 0, cached_s = 0;
  std::vector<double> latency_ms;   // sorted once the stream is done
  std::vector<double> frame_ms;     // in stream order
  std::vector<bool> frame_matched;  // in stream order
  double kernels_at_ready = 0, kernels_after = 0;
  int correct = 0, labelled = 0, errors = 0;
};

}  // namespace

CLI::App* addStreamCommand(CLI::App& app, StreamArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "stream",
      "before deploying: a stream of frames of many sizes and shapes (cut from the query photos) through "
      "a jaguar-server process per backend: start to ready (cold: an empty --pipeline-cache file; then with "
      "the file the cold start wrote), then every frame's latency one after the other (p50, p99, max) and "
      "the device kernels made after ready (there should be none)");
  cmd->add_option("--index", a.index, "index file")->required()->check(CLI::ExistingFile);
  cmd->add_option("queries", a.queries,
                  "photos to cut the frames from: a CSV query,reference (answers are counted) or image files "
                  "and folders")
      ->required();
  cmd->add_option("--frames", a.frames, "frames in the stream")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--sizes", a.sizes, "frame sizes, comma-separated WIDTHxHEIGHT, taken in turn")
      ->capture_default_str();
  cmd->add_option("--backends", a.backends,
                  "cpu and/or vulkan, comma-separated, measured one after the other")
      ->capture_default_str();
  cmd->add_option("--pipelines", a.pipelines, "the server's --pipelines (0: one per core)")
      ->capture_default_str();
  cmd->add_option("--server-program", a.server,
                  "the jaguar-server program (default: the one built beside this)");
  cmd->add_option("--server-arg", a.server_args,
                  "an argument for each jaguar-server (repeat it: --server-arg=--max-frame-pixels "
                  "--server-arg=307200)");
  cmd->add_option("--json", a.json, "also write the rows to this JSON file");
  cmd->footer(
      "Each server runs with --pipeline-cache in a fresh temporary folder (the driver's own disk cache "
      "beside it), and without MESA_SHADER_CACHE_DIR / MESA_SHADER_CACHE_DISABLE from this environment, so "
      "that the cold start is cold. Latency is the client's, one request at a time on one keep-alive "
      "connection, every frame after ready counted. Exit status 1 when a request failed.");
  return cmd;
}

int runStream(const StreamArgs& a) {
  const std::vector<cv::Size> sizes = parseSizes(a.sizes);
  bool labelled = false;
  const std::vector<tools::LabelledQuery> photos = tools::readQueries(a.queries, labelled);
  if (photos.empty()) throw std::invalid_argument("no photos");
  std::vector<cv::Mat> decoded;
  for (const auto& p : photos) {
    cv::Mat img = cv::imread(p.path, cv::IMREAD_COLOR);
    if (img.empty()) throw std::invalid_argument("cannot decode " + p.path);
    decoded.push_back(std::move(img));
  }
  // Frame i: size i of the list in turn, photo i in turn (the sizes change every frame).
  std::vector<Frame> frames;
  for (int i = 0; i < a.frames; ++i) {
    const size_t p = size_t(i) % photos.size();
    const cv::Size s = sizes[size_t(i) % sizes.size()];
    frames.push_back({cutFrame(decoded[p], s), labelled ? photos[p].reference : "", s});
  }
  decoded.clear();
  const std::string program = a.server.empty() ? siblingServer() : a.server;
  std::vector<StreamRow> rows;
  std::stringstream backends(a.backends);
  for (std::string backend; std::getline(backends, backend, ',');) {
    if (backend != "cpu" && backend != "vulkan")
      throw std::invalid_argument("--backends: \"" + backend + "\" is neither cpu nor vulkan");
    StreamRow row;
    row.backend = backend;
    char dir_template[] = "/tmp/jaguar-bench-stream-XXXXXX";
    if (!::mkdtemp(dir_template)) throw std::runtime_error("cannot make a folder in /tmp");
    const std::filesystem::path dir = dir_template;
    const std::vector<std::string> args = {"--index",
                                           a.index,
                                           "--port",
                                           "0",
                                           "--backend",
                                           backend,
                                           "--pipelines",
                                           std::to_string(a.pipelines),
                                           "--log-level",
                                           "info",
                                           "--pipeline-cache",
                                           (dir / "pipelines.bin").string(),
                                           "--allow-other-extractor"};
    std::vector<std::string> all_args = args;
    all_args.insert(all_args.end(), a.server_args.begin(), a.server_args.end());
    std::fprintf(stderr, "  %s: cold start ...\n", backend.c_str());
    {
      ServerProcess cold(program, all_args, 60, true);
      row.cold_s = cold.waitReady();
    }
    std::fprintf(stderr, "  %s: start with the cache file (%.1f s cold) ...\n", backend.c_str(), row.cold_s);
    ServerProcess server(program, all_args, 60, true);
    row.cached_s = server.waitReady();
    httplib::Client c("127.0.0.1", server.port());
    c.set_keep_alive(true);
    c.set_tcp_nodelay(true);
    c.set_read_timeout(300, 0);
    const auto kernels = [&] {
      const auto res = c.Get("/metrics");
      return res && res->status == 200 ? metric(res->body, "jaguar_device_pipelines_created_total") : -1;
    };
    row.kernels_at_ready = kernels();
    std::fprintf(stderr, "  %s: %zu frames (%.1f s to ready with the cache file) ...\n", backend.c_str(),
                 frames.size(), row.cached_s);
    for (const Frame& f : frames) {
      const auto t0 = Clock::now();
      const auto res = c.Post("/v1/recognize", f.jpeg, "image/jpeg");
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      if (!res || res->status != 200) {
        ++row.errors;
        row.frame_ms.push_back(-1);
        row.frame_matched.push_back(false);
        continue;
      }
      row.latency_ms.push_back(ms);
      row.frame_ms.push_back(ms);
      const json j = json::parse(res->body);
      row.frame_matched.push_back(!j["match"].is_null());
      if (labelled) {
        // A label names a reference by id or by name (its file name, for indexed folders).
        const bool none = j["match"].is_null();
        const std::string id = none ? "" : j["match"]["id"].get<std::string>(),
                          name = none ? "" : j["match"]["name"].get<std::string>();
        ++row.labelled;
        row.correct += f.reference.empty() ? none : (id == f.reference || name == f.reference);
      }
    }
    row.kernels_after = kernels();
    std::sort(row.latency_ms.begin(), row.latency_ms.end());
    rows.push_back(std::move(row));
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }

  std::string size_list;
  for (const cv::Size& s : sizes)
    size_list += (size_list.empty() ? "" : " ") + std::to_string(s.width) + "x" + std::to_string(s.height);
  std::printf("jaguar-bench stream: %zu frames over %zu sizes (%s), cut from %zu photos; one client\n",
              frames.size(), sizes.size(), size_list.c_str(), photos.size());
  std::vector<std::vector<std::string>> table = {{"backend", "ready cold s", "ready cached s", "p50 ms",
                                                  "p99 ms", "max ms", "p99/p50", "max/p50",
                                                  "kernels after ready", "correct", "errors"}};
  json out = {
      {"frames", frames.size()}, {"sizes", size_list}, {"photos", photos.size()}, {"rows", json::array()}};
  int errors = 0;
  for (const StreamRow& r : rows) {
    const double p50 = percentile(r.latency_ms, 50), p99 = percentile(r.latency_ms, 99),
                 max = r.latency_ms.empty() ? 0 : r.latency_ms.back();
    const double after = r.kernels_after - r.kernels_at_ready;
    errors += r.errors;
    table.push_back({r.backend, tools::fixed(r.cold_s, 1), tools::fixed(r.cached_s, 1), tools::fixed(p50, 1),
                     tools::fixed(p99, 1), tools::fixed(max, 1), tools::fixed(p50 > 0 ? p99 / p50 : 0, 2),
                     tools::fixed(p50 > 0 ? max / p50 : 0, 2), tools::fixed(after, 0),
                     r.labelled ? std::to_string(r.correct) + "/" + std::to_string(r.labelled) : "-",
                     std::to_string(r.errors)});
    out["rows"].push_back({{"backend", r.backend},
                           {"ready_cold_s", r.cold_s},
                           {"ready_cached_s", r.cached_s},
                           {"p50_ms", p50},
                           {"p99_ms", p99},
                           {"max_ms", max},
                           {"mean_ms", mean(r.latency_ms)},
                           {"kernels_at_ready", r.kernels_at_ready},
                           {"kernels_after_ready", after},
                           {"correct", r.correct},
                           {"labelled", r.labelled},
                           {"errors", r.errors}});
  }
  tools::printTable(table);
  // Where the time goes: each size's frames, matched or not (a frame without a match takes
  // every retry).
  std::printf("\nby frame size (ms, median of the frames with a match / without)\n");
  std::vector<std::vector<std::string>> by_size = {{"size"}};
  for (const StreamRow& r : rows) {
    by_size[0].push_back(r.backend + " matched");
    by_size[0].push_back(r.backend + " none");
  }
  for (size_t k = 0; k < sizes.size(); ++k) {
    std::vector<std::string> line = {std::to_string(sizes[k].width) + "x" + std::to_string(sizes[k].height)};
    for (const StreamRow& r : rows) {
      std::vector<double> hit, miss;
      for (size_t i = k; i < r.frame_ms.size(); i += sizes.size())
        if (r.frame_ms[i] >= 0) (r.frame_matched[i] ? hit : miss).push_back(r.frame_ms[i]);
      const auto cell = [](const std::vector<double>& v) {
        return v.empty() ? std::string("-")
                         : tools::fixed(tools::median(v), 1) + " (" + std::to_string(v.size()) + ")";
      };
      line.push_back(cell(hit));
      line.push_back(cell(miss));
    }
    by_size.push_back(line);
  }
  tools::printTable(by_size);
  for (size_t i = 0; i < rows.size(); ++i) {
    json frames_json = json::array();
    for (size_t k = 0; k < rows[i].frame_ms.size(); ++k)
      frames_json.push_back({{"size", {frames[k].size.width, frames[k].size.height}},
                             {"ms", rows[i].frame_ms[k]},
                             {"matched", bool(rows[i].frame_matched[k])}});
    out["rows"][i]["frames"] = frames_json;
  }
  if (!a.json.empty()) {
    std::ofstream f(a.json);
    f << out.dump(2) << "\n";
    if (!f) throw std::runtime_error("cannot write " + a.json);
    std::printf("rows written to %s\n", a.json.c_str());
  }
  return errors == 0 ? 0 : 1;
}

}  // namespace jaguar::bench
