// The subcommands of jaguar-bench that drive the server: load (concurrent keep-alive clients:
// throughput and latency percentiles, tools/bench_load.cpp), latency (per stage, both backends,
// tools/bench_latency.cpp) and scaling (clients and server processes, tools/bench_scaling.cpp).
#pragma once

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "recognition/recognizer.hpp"

namespace jaguar::bench {

struct LoadArgs {
  std::string index;
  std::vector<std::string> queries;
  std::string clients = "1,2,4,8";
  std::string backends = "cpu,vulkan";  // measured in this order
  std::string pipelines = "0";          // 0: the server's default (one per core)
  int requests = 40;                    // per (backend, pipelines, clients) row
  int warmup = 4;
  int k = ShortlistOptions{}.k;
  std::string url;  // a running server instead of one started here
  std::string json;
  bool require_correct = false;  // exit 1 on a wrong answer (labelled queries)
};
CLI::App* addLoadCommand(CLI::App& app, LoadArgs& args);
int runLoad(const LoadArgs& args);

struct LatencyArgs {
  std::string index;
  std::vector<std::string> queries;
  std::string resolution;  // empty: as stored
  int requests = 100, warmup = 5, k = ShortlistOptions{}.k;
  std::string mode = modeName(ShortlistOptions{}.mode);
  std::string backends = "cpu,vulkan";  // taking turns, request by request
  std::string json;
  RecognizeOptions recognize;  // the defaults, with --retry-scale and --equalised-retry-scales
};
CLI::App* addLatencyCommand(CLI::App& app, LatencyArgs& args);
int runLatency(const LatencyArgs& args);

struct ScalingArgs {
  std::string index;
  std::vector<std::string> queries;
  std::string resolution;
  int max = 10, requests = 30;
  std::string backend = "vulkan", server, plot, json;
  bool no_processes = false;
};
CLI::App* addScalingCommand(CLI::App& app, ScalingArgs& args);
int runScaling(const ScalingArgs& args);

}  // namespace jaguar::bench
