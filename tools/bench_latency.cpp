// jaguar-bench latency: per-stage latency of the Vulkan and the CPU backend side by side, in the
// process and end to end through the HTTP server (the paper's Tables 1-2).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <set>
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
#include "tools/host_cpu.hpp"

// After Eigen: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

#include <nlohmann/json.hpp>

namespace jaguar::bench {

using nlohmann::json;

CLI::App* addLatencyCommand(CLI::App& app, LatencyArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "latency",
      "per-stage latency (mean +- std over --requests recognitions) of the Vulkan and the CPU backend side "
      "by side with their ratio (the paper's Tables 1-2), each stage's device time and the host CPU time per "
      "request (decode excluded): in the process (server side), then end to end "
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
  cli::addRecognizeOptions(*cmd, a.recognize);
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
  options.shortlist.k = a.k;
  options.shortlist.mode = parseMode(a.mode);
  cli::finishRecognizeOptions(options);
  // The backends take turns, request by request in the process and in rounds of kRound
  // requests through HTTP, so that a change of this shared machine's speed during the run
  // reaches both columns alike.
  struct Backend {
    std::string name;
    std::unique_ptr<Context> context;
    std::unique_ptr<Recognizer> recognizer;
    std::unique_ptr<RecognitionServer> server;
  };
  std::vector<Backend> backends;
  // Host CPU time per request: the process's, less the driver's threads (lavapipe's "device"
  // runs on them), which are the ones the contexts start.
  HostCpuClock host_cpu;
  const std::set<pid_t> before_contexts = HostCpuClock::threads();
  for (const std::string& name : backendList(a.backends, "--backends")) {
    Backend b{name, contextFor(name, device), nullptr, nullptr};
    b.recognizer = std::make_unique<Recognizer>(*index, b.context.get(), ExtractorPolicy::AllowOther);
    backends.push_back(std::move(b));
  }
  host_cpu.driverThreadsSince(before_contexts);
  for (int i = 0; i < a.warmup + a.requests; ++i) {
    const Query& q = queries[size_t(i) % queries.size()];
    for (Backend& b : backends) {
      const double cpu_before = host_cpu.hostMs();
      const Recognition r = b.recognizer->recognize(
          std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(q.bytes.data()), q.bytes.size()),
          options);
      const double cpu_ms = host_cpu.hostMs() - cpu_before;
      if (i < a.warmup) continue;
      auto& s = samples[b.name];
      for (const StageTime& t : r.times) add(s, t.label, t.ms);
      for (const StageTime& t : r.device_times) add(s, "device: " + t.label, t.ms);
      double decode_ms = 0;
      for (const StageTime& t : r.times)
        if (t.label == "decode") decode_ms = t.ms;
      add(s, "host CPU (decode excluded)", std::max(0.0, cpu_ms - decode_ms));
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
      "device: %s; %u CPU threads; host CPU: the process's CPU time less the driver's %zu threads'\n",
      queries.size(), a.resolution.empty() ? "" : (" at " + a.resolution).c_str(), a.requests, a.warmup,
      a.mode.c_str(), a.k, retryList(options).c_str(), index->size(), device.c_str(),
      std::thread::hardware_concurrency(), host_cpu.driverThreadCount());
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

}  // namespace jaguar::bench
