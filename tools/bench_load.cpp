// jaguar-bench load: starts jaguar-server's RecognitionServer in this process on a loopback port
// (or targets --server), sends the same query photos from 1..N concurrent clients, each on its own
// keep-alive connection, and reports throughput, latency percentiles and correctness per backend.
#include "tools/bench_load.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "host/recognize_options.hpp"
#include "host/server.hpp"
#include "runtime/sequence.hpp"
#include "tools/bench_server.hpp"
#include "tools/common/plot.hpp"
#include "tools/common/tool_common.hpp"

// After Eigen: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

#include <nlohmann/json.hpp>

namespace jaguar::bench {

using nlohmann::json;

CLI::App* addLoadCommand(CLI::App& app, LoadArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "load",
      "the recognition server under load: starts it here on a loopback port per backend (or uses --server), "
      "sends the queries from 1..N concurrent keep-alive clients, prints throughput, p50/p99 latency "
      "(client side, so queueing included), the server's own time and correctness");
  cmd->add_option("--index", a.index, "index file (jaguar-index build); not with --server");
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
  cmd->add_option("--server", a.url, "a running server's URL (http://host:port) instead of one started here");
  cmd->add_option("--json", a.json, "also write the rows to this JSON file");
  cmd->add_flag("--require-correct", a.require_correct, "exit 1 when a labelled query gets a wrong answer");
  cmd->footer("Exit status 1 when a request failed (or, with --require-correct, an answer was wrong).");
  return cmd;
}

int runLoad(const LoadArgs& a) {
  if (a.url.empty() == a.index.empty())
    throw std::invalid_argument("give --index FILE or --server URL (one)");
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
