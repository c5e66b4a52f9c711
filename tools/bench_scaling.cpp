// jaguar-bench scaling: 1..N clients on one server and 1..N jaguar-server processes (the
// paper's Figure 6).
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
#include "tools/bench_load.hpp"
#include "tools/bench_server.hpp"
#include "tools/common/plot.hpp"
#include "tools/common/tool_common.hpp"

// After Eigen: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

#include <nlohmann/json.hpp>

namespace jaguar::bench {

using nlohmann::json;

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
  cmd->add_option("--server-program", a.server,
                  "the jaguar-server program (default: the one built beside this)");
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
