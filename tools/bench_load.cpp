// jaguar-bench load: starts jaguar-server's RecognitionServer in this process on a loopback port
// (or targets --url), sends the same query photos from 1..N concurrent clients, each on its own
// keep-alive connection, and reports throughput, latency percentiles and correctness per backend.
#include "tools/bench_load.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "host/server.hpp"
#include "runtime/sequence.hpp"
#include "tools/bench_server.hpp"
#include "tools/common/labelled_queries.hpp"
#include "tools/common/plot.hpp"
#include "tools/common/recognize_options.hpp"
#include "tools/common/tool_common.hpp"

// After Eigen: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

#include <nlohmann/json.hpp>

namespace jaguar::bench {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

std::vector<int> intList(const std::string& s, const char* what) {
  std::vector<int> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) try {
      out.push_back(std::stoi(item));
    } catch (const std::exception&) {
      throw std::invalid_argument(std::string(what) + ": \"" + item + "\" is not a number");
    }
  if (out.empty()) throw std::invalid_argument(std::string(what) + " is empty");
  return out;
}

std::vector<std::string> stringList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) out.push_back(item);
  return out;
}

// The backends of a comma list, each "vulkan" or "cpu".
std::vector<std::string> backendList(const std::string& list, const char* option) {
  std::vector<std::string> out = stringList(list);
  for (const std::string& b : out)
    if (b != "vulkan" && b != "cpu")
      throw std::invalid_argument(std::string(option) + ": \"" + b + "\" is neither vulkan nor cpu");
  return out;
}

// A Context for the Vulkan backend (described into `device`); none for the CPU backend.
std::unique_ptr<Context> contextFor(const std::string& backend, std::string& device) {
  if (backend != "vulkan") return nullptr;
  auto context = std::make_unique<Context>();
  device = tools::describe(context->device());
  return context;
}

// "0.75x, 1x equalised, 0.5x equalised, Fisher shortlist", or "none".
std::string retryList(const RecognizeOptions& options) {
  std::string out;
  for (const RetryStep& step : options.retries()) {
    std::ostringstream s;
    if (step.fisher)
      s << "Fisher shortlist";
    else
      s << step.scale << "x" << (step.equalise ? " equalised" : "");
    out += (out.empty() ? "" : ", ") + s.str();
  }
  return out.empty() ? "none" : out;
}

// The recognition server in this process on a free loopback port, request logs off, started
// (pipelines 0: one per core); `recognize`: its settings (a request's k and mode override them).
std::unique_ptr<RecognitionServer> startServer(std::shared_ptr<const IndexFile> index, Context* context,
                                               int pipelines, int queue,
                                               const RecognizeOptions& recognize = {}) {
  ServerOptions o;
  o.recognize = recognize;
  o.port = 0;
  o.pipelines = pipelines;
  o.queue = queue;
  o.log_requests = false;
  auto server =
      std::make_unique<RecognitionServer>(std::move(index), context, ExtractorPolicy::AllowOther, o);
  server->start();
  if (!server->waitUntilReady()) throw std::runtime_error("the server's warm-up failed");
  return server;
}

void writeJson(const std::string& path, const json& j) {
  std::ofstream f(path);
  f << j.dump(2) << "\n";
  if (!f) throw std::runtime_error("cannot write " + path);
}

struct Query {
  std::string bytes, type, reference;
};

struct Row {
  std::string backend;
  int pipelines = 0, clients = 0, requests = 0;
  double seconds = 0;
  std::vector<double> latency_ms, server_ms;
  int correct = 0, wrong = 0, errors = 0;
  double throughput() const { return seconds > 0 ? requests / seconds : 0; }
};

// `requests` requests (query (first + i) % n) from `clients` threads, each with one keep-alive
// connection to ports[client % ports.size()].
Row drive(const std::string& host, const std::vector<int>& ports, const std::vector<Query>& queries,
          bool labelled, int clients, int requests, int k, const std::string& mode = "", int first = 0) {
  Row row;
  row.clients = clients;
  row.requests = requests;
  const std::string path = "/v1/recognize?k=" + std::to_string(k) + (mode.empty() ? "" : "&mode=" + mode);
  std::atomic<int> next{0};
  std::mutex mutex;
  auto worker = [&](int port) {
    httplib::Client c(host, port);
    c.set_keep_alive(true);
    c.set_tcp_nodelay(true);
    c.set_read_timeout(300, 0);
    std::vector<double> latency, server;
    int correct = 0, wrong = 0, errors = 0;
    for (int i; (i = next++) < requests;) {
      const Query& q = queries[size_t(first + i) % queries.size()];
      const auto t0 = Clock::now();
      const auto res = c.Post(path, q.bytes, q.type);
      const double ms = msSince(t0);
      if (!res || res->status != 200) {
        ++errors;
        continue;
      }
      latency.push_back(ms);
      const json j = json::parse(res->body);
      server.push_back(j["timings_ms"]["total"].get<double>());
      const std::string got = j["match"].is_null() ? "" : j["match"]["id"].get<std::string>();
      if (labelled) (got == q.reference ? correct : wrong)++;
    }
    std::lock_guard lock(mutex);
    row.latency_ms.insert(row.latency_ms.end(), latency.begin(), latency.end());
    row.server_ms.insert(row.server_ms.end(), server.begin(), server.end());
    row.correct += correct;
    row.wrong += wrong;
    row.errors += errors;
  };
  const auto t0 = Clock::now();
  std::vector<std::thread> threads;
  for (int t = 0; t < clients; ++t) threads.emplace_back(worker, ports[size_t(t) % ports.size()]);
  for (std::thread& t : threads) t.join();
  row.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  std::sort(row.latency_ms.begin(), row.latency_ms.end());
  return row;
}

// The query files as request bodies: as stored, or (resolution "WxH") resized to that pixel
// count and encoded as JPEG at quality 90, as the AR client sends them.
std::vector<Query> loadQueries(const std::vector<std::string>& sources, const std::string& resolution,
                               bool& labelled) {
  const std::vector<tools::LabelledQuery> listed = tools::readQueries(sources, labelled);
  if (listed.empty()) throw std::invalid_argument("no queries");
  const std::optional<tools::Resolution> size =
      resolution.empty() ? std::nullopt : std::optional(tools::parseResolutions(resolution).at(0));
  std::vector<Query> queries;
  for (const tools::LabelledQuery& q : listed) {
    std::ifstream in(q.path, std::ios::binary);
    if (!in) throw std::invalid_argument("cannot read " + q.path);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    if (size) {
      const cv::Mat img = cv::imdecode(cv::Mat(1, int(bytes.size()), CV_8U, bytes.data()), cv::IMREAD_COLOR);
      if (img.empty()) throw std::invalid_argument("cannot decode " + q.path);
      double sx = 1, sy = 1;
      std::vector<uint8_t> jpeg;
      cv::imencode(".jpg", tools::resizeToPixels(img, *size, sx, sy), jpeg, {cv::IMWRITE_JPEG_QUALITY, 90});
      bytes.assign(jpeg.begin(), jpeg.end());
    }
    const bool png = bytes.size() > 4 && bytes.compare(1, 3, "PNG") == 0;
    queries.push_back({std::move(bytes), png ? "image/png" : "image/jpeg", q.reference});
  }
  return queries;
}

std::string meanStd(const std::vector<double>& v) {
  return tools::fixed(mean(v), 2) + " +- " + tools::fixed(stddev(v), 2);
}

}  // namespace

CLI::App* addLoadCommand(CLI::App& app, LoadArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "load",
      "the recognition server under load: starts it here on a loopback port per backend (or uses --url), "
      "sends the queries from 1..N concurrent keep-alive clients, prints throughput, p50/p99 latency "
      "(client side, so queueing included), the server's own time and correctness");
  cmd->add_option("--index", a.index, "index file (jaguar-index build); not with --url");
  cmd->add_option("queries", a.queries,
                  "query photos: a CSV query,reference (e.g. jaguar-demo-data's queries.csv; answers are "
                  "checked) or image files and folders")
      ->required();
  cmd->add_option("--clients", a.clients, "concurrent clients, comma-separated")->capture_default_str();
  cmd->add_option("--backends", a.backends, "vulkan and/or cpu, comma-separated")->capture_default_str();
  cmd->add_option("--pipelines", a.pipelines,
                  "server pipelines, comma-separated (0: one per core); 1 vs more shows how much requests "
                  "overlap")
      ->capture_default_str();
  cmd->add_option("--requests", a.requests, "requests per row")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--warmup", a.warmup, "requests before each backend's first row, not counted")
      ->capture_default_str();
  cmd->add_option("--k", a.k, "candidates verified per request")->capture_default_str();
  cmd->add_option("--url", a.url, "a running server (http://host:port) instead of one started here");
  cmd->add_option("--json", a.json, "also write the rows to this JSON file");
  cmd->add_flag("--require-correct", a.require_correct, "exit 1 when a labelled query gets a wrong answer");
  cmd->footer("Exit status 1 when a request failed (or, with --require-correct, an answer was wrong).");
  return cmd;
}

int runLoad(const LoadArgs& a) {
  if (a.url.empty() == a.index.empty()) throw std::invalid_argument("give --index FILE or --url URL (one)");
  bool labelled = false;
  const std::vector<Query> queries = loadQueries(a.queries, "", labelled);
  const std::vector<int> clients = intList(a.clients, "--clients");
  const std::vector<int> pipelines = intList(a.pipelines, "--pipelines");

  std::vector<Row> rows;
  std::string device = "remote server " + a.url;
  auto measure = [&](const std::string& backend, const std::string& host, int port, int pipes) {
    for (int i = 0; i < a.warmup; ++i) drive(host, {port}, queries, labelled, 1, 1, a.k);
    for (int c : clients) {
      std::fprintf(stderr, "  %s, %d pipelines, %d clients ...\n", backend.c_str(), pipes, c);
      Row r = drive(host, {port}, queries, labelled, c, a.requests, a.k);
      r.backend = backend;
      r.pipelines = pipes;
      rows.push_back(std::move(r));
    }
  };
  if (!a.url.empty()) {
    httplib::Client probe(a.url);
    const auto res = probe.Get("/healthz");
    if (!res || res->status != 200) throw std::runtime_error("no jaguar-server answers at " + a.url);
    const std::string rest = a.url.substr(a.url.find("://") == std::string::npos ? 0 : a.url.find("://") + 3);
    const size_t colon = rest.rfind(':');
    const std::string host = rest.substr(0, colon);
    const int port = colon == std::string::npos ? 80 : std::stoi(rest.substr(colon + 1));
    measure(json::parse(res->body).value("backend", "remote"), host, port, 0);
  } else {
    auto index = std::make_shared<const IndexFile>(IndexFile::open(a.index));
    device.clear();
    for (const std::string& backend : backendList(a.backends, "--backends")) {
      const std::unique_ptr<Context> context = contextFor(backend, device);
      for (int pipes : pipelines) {
        const auto server = startServer(index, context.get(), pipes,
                                        std::max(16, *std::max_element(clients.begin(), clients.end())));
        const int shown = pipes > 0 ? pipes : int(std::max(1u, std::thread::hardware_concurrency()));
        measure(backend, "127.0.0.1", server->port(), shown);
      }
      if (context) tools::requireCleanValidation(*context);
    }
    if (device.empty()) device = "CPU only";
  }

  std::printf("jaguar-bench load: %zu queries%s, %d requests per row, k = %d; device: %s; %u CPU threads\n",
              queries.size(), labelled ? " (labelled)" : "", a.requests, a.k, device.c_str(),
              std::thread::hardware_concurrency());
  std::vector<std::vector<std::string>> table = {{"backend", "pipelines", "clients", "req/s", "p50 ms",
                                                  "p99 ms", "mean ms", "server ms", "correct", "errors"}};
  for (const Row& r : rows)
    table.push_back({r.backend, std::to_string(r.pipelines), std::to_string(r.clients),
                     tools::fixed(r.throughput(), 2), tools::fixed(percentile(r.latency_ms, 50), 1),
                     tools::fixed(percentile(r.latency_ms, 99), 1), tools::fixed(mean(r.latency_ms), 1),
                     tools::fixed(mean(r.server_ms), 1),
                     labelled ? std::to_string(r.correct) + "/" + std::to_string(r.correct + r.wrong) : "-",
                     std::to_string(r.errors)});
  tools::printTable(table);
  // Vulkan against CPU at the same pipelines and clients.
  std::vector<std::vector<std::string>> ratios = {
      {"pipelines", "clients", "req/s vulkan/cpu", "p50 vulkan/cpu"}};
  for (const Row& v : rows)
    for (const Row& c : rows)
      if (v.backend == "vulkan" && c.backend == "cpu" && v.pipelines == c.pipelines && v.clients == c.clients)
        ratios.push_back({std::to_string(v.pipelines), std::to_string(v.clients),
                          tools::fixed(v.throughput() / c.throughput(), 2),
                          tools::fixed(percentile(v.latency_ms, 50) / percentile(c.latency_ms, 50), 2)});
  if (ratios.size() > 1) {
    std::printf("\n");
    tools::printTable(ratios);
  }
  int errors = 0, wrong = 0;
  for (const Row& r : rows) errors += r.errors, wrong += r.wrong;
  if (!a.json.empty()) {
    json out = {{"device", device}, {"queries", queries.size()}, {"k", a.k}, {"rows", json::array()}};
    for (const Row& r : rows)
      out["rows"].push_back({{"backend", r.backend},
                             {"pipelines", r.pipelines},
                             {"clients", r.clients},
                             {"requests", r.requests},
                             {"throughput_rps", r.throughput()},
                             {"p50_ms", percentile(r.latency_ms, 50)},
                             {"p99_ms", percentile(r.latency_ms, 99)},
                             {"mean_ms", mean(r.latency_ms)},
                             {"server_mean_ms", mean(r.server_ms)},
                             {"correct", r.correct},
                             {"wrong", r.wrong},
                             {"errors", r.errors}});
    writeJson(a.json, out);
    std::printf("rows written to %s\n", a.json.c_str());
  }
  return errors > 0 || (a.require_correct && wrong > 0) ? 1 : 0;
}

}  // namespace jaguar::bench

namespace jaguar::bench {

namespace {

// The options latency and scaling share: the index, the queries, their resolution.
void addIndexAndQueries(CLI::App& cmd, std::string& index, std::vector<std::string>& queries,
                        std::string& resolution) {
  cmd.add_option("--index", index, "index file")->required()->check(CLI::ExistingFile);
  cmd.add_option("queries", queries, "query photos: a CSV query,reference or image files and folders")
      ->required();
  cmd.add_option("--resolution", resolution,
                 "resize each query to this pixel count and JPEG-encode it (q 90)")
      ->capture_default_str();
}

}  // namespace

CLI::App* addLatencyCommand(CLI::App& app, LatencyArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "latency",
      "per-stage latency (mean +- std over --requests recognitions) of the Vulkan and the CPU backend side "
      "by side with their ratio (the paper's Tables 1-2): in the process (server side), then end to end "
      "through the HTTP server on loopback, one client. The backends take turns (request by request, "
      "then in rounds of 10 through HTTP), so that the machine's changes of speed reach both alike");
  addIndexAndQueries(*cmd, a.index, a.queries, a.resolution);
  cmd->add_option("--requests", a.requests, "recognitions per backend (after the warm-up)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--warmup", a.warmup, "recognitions before timing")->capture_default_str();
  cmd->add_option("--backends", a.backends, "vulkan and/or cpu")->capture_default_str();
  cmd->add_option("--k", a.k, "candidates verified")->capture_default_str();
  cmd->add_option("--mode", a.mode, "shortlist: voting or paper")
      ->capture_default_str()
      ->check(CLI::IsMember({"voting", "paper"}));
  cmd->add_option("--json", a.json, "also write the table as JSON");
  tools::addRecognizeOptions(*cmd, a.recognize);
  return cmd;
}

int runLatency(const LatencyArgs& a) {
  bool labelled = false;
  const std::vector<Query> queries = loadQueries(a.queries, a.resolution, labelled);
  auto index = std::make_shared<const IndexFile>(IndexFile::open(a.index));
  // backend -> stage -> samples; stages in first-seen order.
  std::map<std::string, std::map<std::string, std::vector<double>>> samples;
  std::vector<std::string> order;
  auto add = [&](std::map<std::string, std::vector<double>>& s, const std::string& label, double ms) {
    if (std::find(order.begin(), order.end(), label) == order.end()) order.push_back(label);
    s[label].push_back(ms);
  };
  std::string device = "CPU only";
  RecognizeOptions options = a.recognize;
  options.k = a.k;
  options.mode = parseMode(a.mode);
  tools::finishRecognizeOptions(options);
  // The backends take turns, request by request in the process and in rounds of kRound
  // requests through HTTP, so that a change of this shared machine's speed during the run
  // (1.5x within minutes, seen) reaches both columns alike.
  struct Backend {
    std::string name;
    std::unique_ptr<Context> context;
    std::unique_ptr<Recognizer> recognizer;
    std::unique_ptr<RecognitionServer> server;
  };
  std::vector<Backend> backends;
  for (const std::string& name : backendList(a.backends, "--backends")) {
    Backend b{name, contextFor(name, device), nullptr, nullptr};
    b.recognizer = std::make_unique<Recognizer>(*index, b.context.get(), ExtractorPolicy::AllowOther);
    backends.push_back(std::move(b));
  }
  for (int i = 0; i < a.warmup + a.requests; ++i) {
    const Query& q = queries[size_t(i) % queries.size()];
    for (Backend& b : backends) {
      const Recognition r = b.recognizer->recognize(
          std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(q.bytes.data()), q.bytes.size()),
          options);
      if (i < a.warmup) continue;
      auto& s = samples[b.name];
      for (const StageTime& t : r.times) add(s, t.label, t.ms);
      for (const StageTime& t : r.device_times) add(s, "device: " + t.label, t.ms);
    }
  }
  constexpr int kRound = 10;
  for (Backend& b : backends) {
    b.recognizer.reset();
    b.server = startServer(index, b.context.get(), 1, ServerOptions{}.queue, options);
    drive("127.0.0.1", {b.server->port()}, queries, labelled, 1, a.warmup, a.k, a.mode);
  }
  for (int first = 0; first < a.requests; first += kRound)
    for (Backend& b : backends) {
      const int n = std::min(kRound, a.requests - first);
      const Row r = drive("127.0.0.1", {b.server->port()}, queries, labelled, 1, n, a.k, a.mode, first);
      if (r.errors > 0) throw std::runtime_error(std::to_string(r.errors) + " HTTP requests failed");
      auto& s = samples[b.name];
      auto& server = s["server total (HTTP)"];
      auto& latency = s["end to end (HTTP, loopback)"];
      server.insert(server.end(), r.server_ms.begin(), r.server_ms.end());
      latency.insert(latency.end(), r.latency_ms.begin(), r.latency_ms.end());
    }
  for (Backend& b : backends) {
    b.server.reset();
    if (b.context) tools::requireCleanValidation(*b.context);
  }
  order.push_back("server total (HTTP)");
  order.push_back("end to end (HTTP, loopback)");
  std::printf(
      "jaguar-bench latency: %zu queries%s, %d requests per backend after %d warm-up (backends taking "
      "turns), "
      "mode %s, k = %d, retries: %s, %zu "
      "references; "
      "device: %s; %u CPU threads\n",
      queries.size(), a.resolution.empty() ? "" : (" at " + a.resolution).c_str(), a.requests, a.warmup,
      a.mode.c_str(), a.k, retryList(options).c_str(), index->size(), device.c_str(),
      std::thread::hardware_concurrency());
  std::vector<std::vector<std::string>> table = {{"stage (ms)"}};
  for (const auto& [backend, _] : samples) table[0].push_back(backend + " mean +- std");
  const bool both = samples.count("vulkan") && samples.count("cpu");
  if (both) table[0].push_back("vulkan/cpu");
  for (const std::string& stage : order) {
    std::vector<std::string> line = {stage};
    for (const auto& [backend, s] : samples) line.push_back(s.count(stage) ? meanStd(s.at(stage)) : "-");
    if (both) {
      const auto& v = samples["vulkan"];
      const auto& c = samples["cpu"];
      line.push_back(v.count(stage) && c.count(stage) && mean(c.at(stage)) > 0
                         ? tools::fixed(mean(v.at(stage)) / mean(c.at(stage)), 2)
                         : "-");
    }
    table.push_back(line);
  }
  tools::printTable(table);
  if (!a.json.empty()) {
    json out = {{"device", device}, {"references", index->size()}, {"requests", a.requests}, {"mode", a.mode},
                {"k", a.k},         {"stages", json::array()}};
    for (const std::string& stage : order) {
      json row = {{"stage", stage}};
      for (const auto& [backend, s] : samples)
        if (s.count(stage)) row[backend] = {{"mean_ms", mean(s.at(stage))}, {"std_ms", stddev(s.at(stage))}};
      out["stages"].push_back(row);
    }
    writeJson(a.json, out);
  }
  return 0;
}

CLI::App* addScalingCommand(CLI::App& app, ScalingArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "scaling",
      "scaling (the paper's Figure 6): 1..N concurrent clients on one server, and 1..N jaguar-server "
      "processes sharing the device, one client each: mean, std, p99 latency and throughput, table and PNG "
      "plot");
  addIndexAndQueries(*cmd, a.index, a.queries, a.resolution);
  cmd->add_option("--max", a.max, "largest number of clients and of processes")->capture_default_str();
  cmd->add_option("--requests", a.requests, "requests per point")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--backend", a.backend, "vulkan or cpu")
      ->capture_default_str()
      ->check(CLI::IsMember({"vulkan", "cpu"}));
  cmd->add_option("--server", a.server, "the jaguar-server program (default: the one built beside this)");
  cmd->add_flag("--no-processes", a.no_processes, "skip the several-processes experiment");
  cmd->add_option("--plot", a.plot,
                  "write mean latency and throughput against N as PNG (FILE and FILE with "
                  "_throughput before .png)");
  cmd->add_option("--json", a.json, "also write the points as JSON");
  return cmd;
}

int runScaling(const ScalingArgs& a) {
  bool labelled = false;
  const std::vector<Query> queries = loadQueries(a.queries, a.resolution, labelled);
  struct Point {
    std::string experiment;
    int n;
    Row row;
  };
  std::vector<Point> points;
  std::string device = "CPU only";
  {
    auto index = std::make_shared<const IndexFile>(IndexFile::open(a.index));
    const std::unique_ptr<Context> context = contextFor(a.backend, device);
    const auto server = startServer(index, context.get(), 0, std::max(16, a.max));
    drive("127.0.0.1", {server->port()}, queries, labelled, 1, 2, 1);  // warm-up
    for (int n = 1; n <= a.max; ++n) {
      std::fprintf(stderr, "  %d clients, one server ...\n", n);
      points.push_back(
          {"clients", n, drive("127.0.0.1", {server->port()}, queries, labelled, n, a.requests, 1)});
    }
  }
  if (!a.no_processes) {
    const std::string program = a.server.empty() ? siblingServer() : a.server;
    for (int n = 1; n <= a.max; ++n) {
      std::fprintf(stderr, "  %d server processes, one client each ...\n", n);
      std::vector<std::unique_ptr<ServerProcess>> servers;
      std::vector<int> ports;
      for (int i = 0; i < n; ++i) {
        servers.push_back(std::make_unique<ServerProcess>(
            program,
            std::vector<std::string>{"--index", a.index, "--port", "0", "--pipelines", "1", "--backend",
                                     a.backend, "--allow-other-extractor", "--log-level", "info"}));
        servers.back()->waitReady();
        ports.push_back(servers.back()->port());
        drive("127.0.0.1", {ports.back()}, queries, labelled, 1, 1, 1);  // warm-up
      }
      points.push_back({"processes", n, drive("127.0.0.1", ports, queries, labelled, n, a.requests, 1)});
    }
  }
  std::printf(
      "jaguar-bench scaling: %zu queries%s, %d requests per point, backend %s; device: %s; %u CPU threads\n",
      queries.size(), a.resolution.empty() ? "" : (" at " + a.resolution).c_str(), a.requests,
      a.backend.c_str(), device.c_str(), std::thread::hardware_concurrency());
  std::vector<std::vector<std::string>> table = {
      {"experiment", "N", "req/s", "mean ms", "std ms", "p99 ms", "server ms", "errors"}};
  int errors = 0;
  for (const Point& p : points) {
    errors += p.row.errors;
    table.push_back({p.experiment, std::to_string(p.n), tools::fixed(p.row.throughput(), 2),
                     tools::fixed(mean(p.row.latency_ms), 1), tools::fixed(stddev(p.row.latency_ms), 1),
                     tools::fixed(percentile(p.row.latency_ms, 99), 1),
                     tools::fixed(mean(p.row.server_ms), 1), std::to_string(p.row.errors)});
  }
  tools::printTable(table);
  if (!a.plot.empty()) {
    std::vector<tools::Series> latency, throughput;
    for (const std::string e : {"clients", "processes"}) {
      tools::Series m{e + ", mean", {}, {}}, p99{e + ", p99", {}, {}}, t{e, {}, {}};
      for (const Point& p : points)
        if (p.experiment == e) {
          m.x.push_back(p.n), m.y.push_back(mean(p.row.latency_ms));
          p99.x.push_back(p.n), p99.y.push_back(percentile(p.row.latency_ms, 99));
          t.x.push_back(p.n), t.y.push_back(p.row.throughput());
        }
      if (m.x.empty()) continue;
      latency.push_back(m);
      latency.push_back(p99);
      throughput.push_back(t);
    }
    tools::PlotOptions po;
    const std::string on = a.backend + " on " + device.substr(0, device.find(" ("));
    po.title = "Latency: N clients on one server / N server processes (" + on + ")";
    po.x_label = "N (clients, or processes with one client each)";
    po.y_label = "latency (ms)";
    po.integer_x = true;
    tools::writeLinePlot(a.plot, latency, po);
    po.title = "Throughput (" + on + ")";
    po.y_label = "requests / s";
    std::string tp = a.plot;
    tp.insert(tp.size() - (tp.size() >= 4 && tp.substr(tp.size() - 4) == ".png" ? 4 : 0), "_throughput");
    tools::writeLinePlot(tp, throughput, po);
    std::printf("plots: %s, %s\n", a.plot.c_str(), tp.c_str());
  }
  if (!a.json.empty()) {
    json out = {{"device", device}, {"backend", a.backend}, {"points", json::array()}};
    for (const Point& p : points)
      out["points"].push_back({{"experiment", p.experiment},
                               {"n", p.n},
                               {"throughput_rps", p.row.throughput()},
                               {"mean_ms", mean(p.row.latency_ms)},
                               {"std_ms", stddev(p.row.latency_ms)},
                               {"p99_ms", percentile(p.row.latency_ms, 99)},
                               {"errors", p.row.errors}});
    writeJson(a.json, out);
  }
  return errors == 0 ? 0 : 1;
}

}  // namespace jaguar::bench
